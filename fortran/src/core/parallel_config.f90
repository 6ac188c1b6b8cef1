!> Below these particle counts a loop runs on one thread: starting a team and meeting at its
!> barrier costs more than the loop, and on a loaded machine every barrier can cost a whole
!> scheduler time slice. Light loops do a few flops per particle; pair loops do one pass over
!> the particle's neighbours. thread_share: how a team cuts a range into static shares.
module parallel_config
  use kinds, only: i8
  implicit none
  private
  public :: parallel_light, parallel_pairs, thread_share

  integer, parameter :: parallel_light = 20000
  integer, parameter :: parallel_pairs = 1000

contains

  !> The calling thread's static share first..last of 1..n (all of it outside a parallel
  !> region; empty, last < first, when the team outnumbers n), and where asked for the thread's
  !> number (from 0) and the team's size. The shares depend only on n and the team size.
  subroutine thread_share(n, first, last, thread, threads)
    !$ use omp_lib, only: omp_get_thread_num, omp_get_num_threads
    integer, intent(in) :: n
    integer, intent(out) :: first, last
    integer, intent(out), optional :: thread, threads
    integer :: me, team

    me = 0
    team = 1
    !$ me = omp_get_thread_num()
    !$ team = omp_get_num_threads()
    first = 1 + int((int(n, i8) * me) / team)
    last = int((int(n, i8) * (me + 1)) / team)
    if (present(thread)) thread = me
    if (present(threads)) threads = team
  end subroutine thread_share
end module parallel_config
