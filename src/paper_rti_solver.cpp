// The one explicit instantiation of the paper's solvers and NLP (solvers/paper_rti_solver.hpp).
#include "sightline/solvers/paper_rti_solver.hpp"

namespace sightline {

template class ShootingSolver<PaperOcp>;
template class RtiSolver<PaperOcp>;
template class SqpSolver<PaperOcp>;
template class OcpNlp<PaperOcp>;

}  // namespace sightline
