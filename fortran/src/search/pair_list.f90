!> Neighbour pairs in compressed rows: the neighbours of particle i are
!> neighbour(start(i) : start(i+1)-1). Each pair is stored from both sides, so a particle's sums
!> run over its own row in a fixed order: results are then identical for any thread count, and
!> no two threads ever write the same particle. Kernel values and gradients are stored with the
!> pairs (grad_i W_ij in dwdx), computed once per step by the search.
module pair_list
  use kinds, only: dp
  implicit none
  private
  public :: pair_list_t, grow

  type :: pair_list_t
    integer :: n = 0                      !< particles
    integer :: n_entries = 0              !< directed entries = 2 x pairs
    integer, allocatable :: start(:)      !< (n + 1)
    integer, allocatable :: neighbour(:)  !< (n_entries)
    real(dp), allocatable :: w(:)         !< W(r_ij, h_ij)
    real(dp), allocatable :: dwdx(:, :)   !< (dim, n_entries): grad_i W_ij
  end type pair_list_t

contains

  !> Double an integer buffer, keeping its contents (row buffers of the searches).
  subroutine grow(buffer)
    integer, allocatable, intent(inout) :: buffer(:)
    integer, allocatable :: bigger(:)

    allocate (bigger(max(2 * size(buffer), 64)))
    bigger(1:size(buffer)) = buffer
    call move_alloc(bigger, buffer)
  end subroutine grow

end module pair_list
