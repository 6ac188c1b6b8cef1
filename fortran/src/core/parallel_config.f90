!> Below these particle counts a loop runs on one thread: starting a team and meeting at its
!> barrier costs more than the loop, and on a loaded machine every barrier can cost a whole
!> scheduler time slice. Light loops do a few flops per particle; pair loops do one pass over
!> the particle's neighbours.
module parallel_config
  implicit none
  private
  public :: parallel_light, parallel_pairs

  integer, parameter :: parallel_light = 20000
  integer, parameter :: parallel_pairs = 1000
end module parallel_config
