!> Neighbour pairs in compressed rows: the neighbours of particle i are
!> neighbour(start(i) : start(i+1)-1). Each pair is stored from both sides, so a particle's sums
!> run over its own row in a fixed order: results are then identical for any thread count, and
!> no two threads ever write the same particle. Kernel values and gradients are stored with the
!> pairs, computed once per step by the search. The gradient is kept as one number per entry,
!> grad_i W_ij = gradient_factor * (x_i - x_j) with gradient_factor = (dW/dr)/r: the sums need
!> x_i - x_j anyway, and storing 8 bytes instead of 8 dim keeps the streamed pair data small.
!> A run whose sums read no W (simulation:kernel_values_needed) asks the position code for the
!> gradient factors alone: w then holds signalling NaNs (has_values false), so a sum that read
!> it anyway would trap in the debug build and fail the finite-value check of a step.
module pair_list
  use, intrinsic :: ieee_arithmetic, only: ieee_value, ieee_signaling_nan
  use kinds, only: dp
  implicit none
  private
  public :: pair_list_t, grow, set_rows, empty_rows

  type :: pair_list_t
    integer :: n = 0                      !< particles
    integer :: n_entries = 0              !< directed entries = 2 x pairs
    integer, allocatable :: start(:)      !< (n + 1)
    integer, allocatable :: neighbour(:)  !< (n_entries)
    real(dp), allocatable :: w(:)         !< W(r_ij, h_ij)
    real(dp), allocatable :: gradient_factor(:)   !< (dW/dr)/r at r_ij, 0 for coincident particles
    !> w holds W_ij; false (w signalling NaNs) only for the position code's lists without W. (The
    !> benchmarks' searches with kernel_values false leave w unset in every method.)
    logical :: has_values = .true.
  end type pair_list_t

contains

  !> Row starts from row lengths, and room for the entries (kept between steps, grown by 1/8
  !> more than needed so that small changes of the pair count do not reallocate). With `values`
  !> false the entries will get no W: w is filled with signalling NaNs once (see above).
  subroutine set_rows(pairs, counts, dim, values)
    type(pair_list_t), intent(inout) :: pairs
    integer, intent(in) :: counts(:), dim
    logical, intent(in), optional :: values
    integer :: i, n, capacity
    logical :: with_values, fresh

    n = size(counts)
    pairs%n = n
    if (allocated(pairs%start)) then
      if (size(pairs%start) /= n + 1) deallocate (pairs%start)
    end if
    if (.not. allocated(pairs%start)) allocate (pairs%start(n + 1))
    pairs%start(1) = 1
    do i = 1, n
      pairs%start(i + 1) = pairs%start(i) + counts(i)
    end do
    pairs%n_entries = pairs%start(n + 1) - 1
    if (allocated(pairs%neighbour)) then
      if (size(pairs%neighbour) < pairs%n_entries) deallocate (pairs%neighbour, pairs%w, pairs%gradient_factor)
    end if
    fresh = .not. allocated(pairs%neighbour)
    if (fresh) then
      capacity = max(pairs%n_entries + pairs%n_entries / 8, 1)
      allocate (pairs%neighbour(capacity), pairs%w(capacity), pairs%gradient_factor(capacity))
    end if
    with_values = .true.
    if (present(values)) with_values = values
    if (.not. with_values .and. (fresh .or. pairs%has_values)) pairs%w = ieee_value(1.0_dp, ieee_signaling_nan)
    pairs%has_values = with_values
  end subroutine set_rows

  !> Empty the rows of the particles where `keep` is false, keeping every other row as it is
  !> (an MPI rank sums only its own particles' rows: its halo copies are refreshed from their
  !> owners after each pass). Entries move forward in place.
  subroutine empty_rows(pairs, keep)
    type(pair_list_t), intent(inout) :: pairs
    logical, intent(in) :: keep(:)
    integer :: i, k, at, first, last

    at = 1
    do i = 1, pairs%n
      first = pairs%start(i)
      last = pairs%start(i + 1) - 1
      pairs%start(i) = at
      if (.not. keep(i)) cycle
      do k = first, last
        pairs%neighbour(at) = pairs%neighbour(k)
        pairs%w(at) = pairs%w(k)
        pairs%gradient_factor(at) = pairs%gradient_factor(k)
        at = at + 1
      end do
    end do
    pairs%start(pairs%n + 1) = at
    pairs%n_entries = at - 1
  end subroutine empty_rows

  !> Double an integer buffer, keeping its contents (row buffers of the searches).
  subroutine grow(buffer)
    integer, allocatable, intent(inout) :: buffer(:)
    integer, allocatable :: bigger(:)

    allocate (bigger(max(2 * size(buffer), 64)))
    bigger(1:size(buffer)) = buffer
    call move_alloc(bigger, buffer)
  end subroutine grow

end module pair_list
