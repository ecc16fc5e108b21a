# The test python.install: installs the build into a scratch prefix, then imports sightline from
# there with only PYTHONPATH set (docs/python.md) and flies three steps.
#   cmake -DBUILD=<build dir> -DPREFIX=<scratch prefix> -DSITE=<site dir under the prefix>
#         -DPYTHON=<interpreter> -P install_test.cmake
file(REMOVE_RECURSE ${PREFIX})
execute_process(COMMAND ${CMAKE_COMMAND} --install ${BUILD} --prefix ${PREFIX} OUTPUT_QUIET RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install ${BUILD} --prefix ${PREFIX} failed: ${rc}")
endif()
string(CONCAT code "import sightline; assert sightline.__file__.startswith('${PREFIX}/'), sightline.__file__; "
            "print(sightline.__file__, len(sightline.fly(sightline.default_scenario(), max_steps=3)), 'steps')")
execute_process(COMMAND ${CMAKE_COMMAND} -E env --unset=PYTHONPATH PYTHONPATH=${PREFIX}/${SITE} ${PYTHON} -c "${code}"
                WORKING_DIRECTORY / RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "import sightline from ${PREFIX}/${SITE} failed: ${rc}")
endif()
