// The one explicit instantiation of the paper's solver and NLP (solvers/paper_rti_solver.hpp).
#include "sightline/solvers/paper_rti_solver.hpp"

namespace sightline {

template class RtiSolver<PaperOcp>;
template class OcpNlp<PaperOcp>;

}  // namespace sightline
