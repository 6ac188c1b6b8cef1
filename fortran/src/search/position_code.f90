!> The position-code neighbour search (Oldenburg & Nilsson 1994; thesis Paper A, "Contact
!> search algorithm").
!>
!> Global search: space is cut into cubic boxes of side b; a particle's position code packs its
!> box indices, code = bx + 2^21 by + 2^42 bz (21 bits an axis, counted from the bounding box,
!> so 2 million boxes an axis instead of the thesis's 1024). Codes are sorted and the particles
!> reordered into code order. For each particle the boxes met by its expanded territory (the
!> support plus a skin h_t) form, for each (by, bz), one contiguous run of codes, found by
!> binary search; the particles in these runs within the territory are its candidates.
!> Local search (every step): candidates within the actual support kappa h_ij, with
!> h_ij = (h_i + h_j)/2, are the pairs.
module position_code
  use kinds, only: dp, i8
  use pair_list, only: pair_list_t
  use sorting, only: insertion_sort, radix_sort
  implicit none
  private
  public :: code_grid_t, compute_codes, sort_codes, build_candidates, candidates_to_pairs
  public :: sort_auto, sort_insertion, sort_radix

  integer, parameter :: sort_auto = 1, sort_insertion = 2, sort_radix = 3
  integer, parameter :: axis_bits = 21
  integer(i8), parameter :: axis_span = 2_i8**axis_bits

  !> The box grid of the last global search.
  type :: code_grid_t
    integer :: dim = 1
    real(dp) :: origin(3) = 0.0_dp
    real(dp) :: box = 1.0_dp          !< box side b
    integer(i8) :: boxes(3) = 1       !< boxes per axis
  end type code_grid_t

contains

  !> Box grid over the bounding box and the position code of every particle.
  subroutine compute_codes(x, box, grid, codes)
    real(dp), intent(in) :: x(:, :), box
    type(code_grid_t), intent(out) :: grid
    integer(i8), intent(out) :: codes(:)
    integer :: i, d, dim
    real(dp) :: upper(3), side
    integer(i8) :: b(3)

    dim = size(x, 1)
    grid%dim = dim
    grid%origin = 0.0_dp
    upper = 0.0_dp
    if (size(x, 2) > 0) then
      grid%origin(1:dim) = minval(x, dim=2)
      upper(1:dim) = maxval(x, dim=2)
    end if
    ! A domain wider than 2^21 boxes gets bigger boxes: still exact, only more candidates.
    side = box
    do d = 1, dim
      side = max(side, (upper(d) - grid%origin(d)) / real(axis_span - 2, dp))
    end do
    grid%box = side
    grid%boxes = 1
    do d = 1, dim
      grid%boxes(d) = int((upper(d) - grid%origin(d)) / side, i8) + 1
    end do
    !$omp parallel do default(none) shared(x, grid, codes, dim) private(i, b) schedule(static)
    do i = 1, size(x, 2)
      b = 0
      b(1:dim) = box_index(x(1:dim, i), grid)
      codes(i) = b(1) + axis_span * (b(2) + axis_span * b(3))
    end do
    !$omp end parallel do
  end subroutine compute_codes

  pure function box_index(position, grid) result(b)
    real(dp), intent(in) :: position(:)
    type(code_grid_t), intent(in) :: grid
    integer(i8) :: b(size(position))
    integer :: d

    do d = 1, size(position)
      b(d) = min(max(int((position(d) - grid%origin(d)) / grid%box, i8), 0_i8), grid%boxes(d) - 1)
    end do
  end function box_index

  !> Sort codes; order(k) is the particle that goes to place k. `previous_sorted` says the
  !> particles are still in the order of the last sort, so insertion sort has nearly sorted
  !> input. `used` returns the sort that ran (sort_insertion or sort_radix).
  subroutine sort_codes(codes, order, method, previous_sorted, used)
    integer(i8), intent(inout) :: codes(:)
    integer, intent(out) :: order(:)
    integer, intent(in) :: method
    logical, intent(in) :: previous_sorted
    integer, intent(out) :: used
    integer :: k
    logical :: completed

    order = [(k, k = 1, size(codes))]
    select case (method)
    case (sort_insertion)
      call insertion_sort(codes, order)
      used = sort_insertion
    case (sort_radix)
      call radix_sort(codes, order)
      used = sort_radix
    case default
      ! Insertion sort while the keys are nearly sorted; radix once it has shifted 8 N keys.
      used = sort_radix
      if (previous_sorted) then
        call insertion_sort(codes, order, budget=8_i8 * size(codes) + 64_i8, completed=completed)
        if (completed) then
          used = sort_insertion
          return
        end if
      end if
      call radix_sort(codes, order)
    end select
  end subroutine sort_codes

  !> Candidates of every particle: the particles within kappa h_ij + skin, found in the code
  !> runs of the boxes that the territory meets. x and codes are in code order.
  subroutine build_candidates(x, h, codes, grid, kappa, skin, start, candidates)
    real(dp), intent(in) :: x(:, :), h(:), kappa, skin
    integer(i8), intent(in) :: codes(:)
    type(code_grid_t), intent(in) :: grid
    integer, allocatable, intent(inout) :: start(:), candidates(:)
    integer, allocatable :: counts(:)
    integer :: n, i, pass, k, count
    real(dp) :: h_max

    n = size(x, 2)
    h_max = 0.0_dp
    if (n > 0) h_max = maxval(h)
    allocate (counts(n))
    if (allocated(start)) deallocate (start)
    allocate (start(n + 1))
    if (.not. allocated(candidates)) allocate (candidates(0))
    do pass = 1, 2
      !$omp parallel do default(none) shared(x, h, codes, grid, kappa, skin, h_max, counts, start, &
      !$omp candidates, n, pass) private(i, count, k) schedule(dynamic, 256)
      do i = 1, n
        if (pass == 1) then
          call scan_territory(i, x, h, codes, grid, kappa, skin, h_max, count)
          counts(i) = count
        else
          k = start(i)
          call scan_territory(i, x, h, codes, grid, kappa, skin, h_max, count, candidates(k:))
        end if
      end do
      !$omp end parallel do
      if (pass == 1) then
        start(1) = 1
        do i = 1, n
          start(i + 1) = start(i) + counts(i)
        end do
        if (size(candidates) < start(n + 1) - 1) then
          deallocate (candidates)
          allocate (candidates(start(n + 1) - 1 + n))   ! some room for the next global search
        end if
      end if
    end do
  end subroutine build_candidates

  !> Count (or store, when `found` is present) particle i's candidates.
  subroutine scan_territory(i, x, h, codes, grid, kappa, skin, h_max, count, found)
    integer, intent(in) :: i
    real(dp), intent(in) :: x(:, :), h(:), kappa, skin, h_max
    integer(i8), intent(in) :: codes(:)
    type(code_grid_t), intent(in) :: grid
    integer, intent(out) :: count
    integer, intent(inout), optional :: found(:)
    integer :: dim, j, first, last
    integer(i8) :: lo(3), hi(3), by, bz, key_lo, key_hi
    real(dp) :: radius, reach, r2

    dim = grid%dim
    ! The territory holds every j with r_ij < kappa h_ij + skin <= kappa (h_i + h_max)/2 + skin.
    radius = kappa * 0.5_dp * (h(i) + h_max) + skin
    lo = 0
    hi = 0
    lo(1:dim) = box_index(x(1:dim, i) - radius, grid)
    hi(1:dim) = box_index(x(1:dim, i) + radius, grid)
    count = 0
    do bz = lo(3), hi(3)
      do by = lo(2), hi(2)
        key_lo = lo(1) + axis_span * (by + axis_span * bz)
        key_hi = hi(1) + axis_span * (by + axis_span * bz)
        first = lower_bound(codes, key_lo)
        last = lower_bound(codes, key_hi + 1_i8) - 1
        do j = first, last
          if (j == i) cycle
          reach = kappa * 0.5_dp * (h(i) + h(j)) + skin
          r2 = sum((x(1:dim, i) - x(1:dim, j))**2)
          if (r2 < reach * reach) then
            count = count + 1
            if (present(found)) found(count) = j
          end if
        end do
      end do
    end do
  end subroutine scan_territory

  !> First index k with codes(k) >= key (size + 1 if none).
  pure integer function lower_bound(codes, key) result(first)
    integer(i8), intent(in) :: codes(:)
    integer(i8), intent(in) :: key
    integer :: lo, hi, mid

    lo = 1
    hi = size(codes) + 1
    do while (lo < hi)
      mid = lo + (hi - lo) / 2
      if (codes(mid) < key) then
        lo = mid + 1
      else
        hi = mid
      end if
    end do
    first = lo
  end function lower_bound

  !> Local search: the candidates inside the support kappa h_ij become the pair list.
  subroutine candidates_to_pairs(x, h, kappa, start, candidates, pairs)
    real(dp), intent(in) :: x(:, :), h(:), kappa
    integer, intent(in) :: start(:), candidates(:)
    type(pair_list_t), intent(inout) :: pairs
    integer :: n, i, j, k, count, dim
    integer, allocatable :: counts(:)
    logical, allocatable :: inside(:)
    real(dp) :: reach, r2

    n = size(x, 2)
    dim = size(x, 1)
    allocate (counts(n), inside(max(start(n + 1) - 1, 0)))
    !$omp parallel do default(none) shared(x, h, kappa, start, candidates, counts, inside, n, dim) &
    !$omp private(i, j, k, count, reach, r2) schedule(static)
    do i = 1, n
      count = 0
      do k = start(i), start(i + 1) - 1
        j = candidates(k)
        reach = kappa * 0.5_dp * (h(i) + h(j))
        r2 = sum((x(1:dim, i) - x(1:dim, j))**2)
        inside(k) = r2 < reach * reach
        if (inside(k)) count = count + 1
      end do
      counts(i) = count
    end do
    !$omp end parallel do

    pairs%n = n
    if (allocated(pairs%start)) deallocate (pairs%start)
    allocate (pairs%start(n + 1))
    pairs%start(1) = 1
    do i = 1, n
      pairs%start(i + 1) = pairs%start(i) + counts(i)
    end do
    pairs%n_entries = pairs%start(n + 1) - 1
    if (allocated(pairs%neighbour)) then
      if (size(pairs%neighbour) < pairs%n_entries .or. size(pairs%dwdx, 1) /= dim) &
        deallocate (pairs%neighbour, pairs%w, pairs%dwdx)
    end if
    if (.not. allocated(pairs%neighbour)) then
      count = pairs%n_entries + pairs%n_entries / 8
      allocate (pairs%neighbour(count), pairs%w(count), pairs%dwdx(dim, count))
    end if

    !$omp parallel do default(none) shared(start, candidates, inside, pairs, n) private(i, k, count) &
    !$omp schedule(static)
    do i = 1, n
      count = pairs%start(i)
      do k = start(i), start(i + 1) - 1
        if (inside(k)) then
          pairs%neighbour(count) = candidates(k)
          count = count + 1
        end if
      end do
    end do
    !$omp end parallel do
  end subroutine candidates_to_pairs

end module position_code
