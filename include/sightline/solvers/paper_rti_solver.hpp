#pragma once
// The paper's solvers, RtiSolver<PaperOcp> and SqpSolver<PaperOcp> (with the ShootingSolver
// they share), and its NLP, OcpNlp<PaperOcp>, compiled once in libsightline. Including this
// header instead of instantiating them in every translation unit saves each unit that
// instantiation (about 40 s of -O3 compile time for the solver); the code and its speed are
// the same. A unit that includes rti_solver.hpp or sqp_solver.hpp and paper_problem.hpp
// without this header still works: it instantiates its own copy, as for any other OCP type.

#include "sightline/ocp/paper_problem.hpp"
#include "sightline/solvers/ocp_nlp.hpp"
#include "sightline/solvers/rti_solver.hpp"
#include "sightline/solvers/sqp_solver.hpp"

namespace sightline {

extern template class ShootingSolver<PaperOcp>;
extern template class RtiSolver<PaperOcp>;
extern template class SqpSolver<PaperOcp>;
extern template class OcpNlp<PaperOcp>;

}  // namespace sightline
