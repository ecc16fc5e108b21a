# Tests for include/sightline/solvers/
if(SIGHTLINE_WITH_IPOPT)
  sightline_add_test(test_ipopt_solver test_ipopt_solver.cpp)
endif()
sightline_add_test(test_dense_qp test_dense_qp.cpp)
sightline_add_test(test_rti_solver test_rti_solver.cpp)
sightline_add_test(test_rti_threads test_rti_threads.cpp)
sightline_add_test(test_swept_rows test_swept_rows.cpp)
sightline_add_test(test_exact_hessian test_exact_hessian.cpp)
