!> Cell-linked-list neighbour search (the Liu & Liu `link_list`, with cells sized to the
!> largest support and the grid laid over the particles' bounding box at every call instead of
!> a fixed global box). Particles are bucketed by a counting sort over cells; each particle
!> scans the 3^d cells around its own.
module cell_list
  use kinds, only: dp, i8
  use parallel_config, only: parallel_light, parallel_pairs, thread_share
  use pair_list, only: pair_list_t, grow, set_rows
  implicit none
  private
  public :: find_pairs_cell_list

  !> Cells are never more than this many per particle: a sparse domain gets bigger cells.
  integer, parameter :: cells_per_particle = 4

contains

  subroutine find_pairs_cell_list(x, h, kappa, pairs)
    real(dp), intent(in) :: x(:, :), h(:), kappa
    type(pair_list_t), intent(inout) :: pairs
    integer :: n, dim, i, d, c, count, k, first, last, used
    integer, allocatable :: buffer(:)
    real(dp) :: origin(3), upper(3), side
    integer(i8) :: cells(3), total_cells, limit
    integer, allocatable :: cell_of(:), cell_start(:), members(:), counts(:), fill(:)

    n = size(x, 2)
    dim = size(x, 1)
    allocate (counts(n))
    if (n == 0) then
      call set_rows(pairs, counts, dim)
      return
    end if

    origin = 0.0_dp
    upper = 0.0_dp
    origin(1:dim) = minval(x, dim=2)
    upper(1:dim) = maxval(x, dim=2)
    side = kappa * maxval(h)
    limit = int(cells_per_particle, i8) * n + 64
    do
      cells = 1
      do d = 1, dim
        cells(d) = int((upper(d) - origin(d)) / side, i8) + 1
      end do
      total_cells = product(cells)
      if (total_cells <= limit) exit
      side = side * 1.5_dp
    end do

    ! Counting sort of particles by cell.
    allocate (cell_of(n), cell_start(total_cells + 1), members(n), fill(total_cells))
    cell_start = 0
    do i = 1, n
      cell_of(i) = cell_number(x(1:dim, i), origin, side, cells, dim)
      cell_start(cell_of(i) + 1) = cell_start(cell_of(i) + 1) + 1
    end do
    cell_start(1) = 1
    do c = 1, int(total_cells)
      cell_start(c + 1) = cell_start(c + 1) + cell_start(c)
    end do
    fill = cell_start(1:total_cells)
    do i = 1, n
      members(fill(cell_of(i))) = i
      fill(cell_of(i)) = fill(cell_of(i)) + 1
    end do

    ! One pass: each thread scans a contiguous range of particles into its own buffer; rows are
    ! then copied into place, so the list is the same for any thread count.
    !$omp parallel default(none) shared(x, h, kappa, origin, side, cells, dim, cell_start, members, &
    !$omp counts, pairs, n) private(first, last, buffer, used, i, k, count) if(n >= parallel_pairs)
    call thread_share(n, first, last)
    allocate (buffer(1024))
    used = 0
    do i = first, last
      call scan_cells(i, x, h, kappa, origin, side, cells, dim, cell_start, members, buffer, used, count)
      counts(i) = count
    end do
    !$omp barrier
    !$omp single
    call set_rows(pairs, counts, dim)
    !$omp end single
    if (last >= first) pairs%neighbour(pairs%start(first):pairs%start(last + 1) - 1) = buffer(1:used)
    !$omp end parallel
  end subroutine find_pairs_cell_list

  !> Cell number, 1-based, of a position.
  pure integer function cell_number(position, origin, side, cells, dim) result(c)
    real(dp), intent(in) :: position(:), origin(3), side
    integer(i8), intent(in) :: cells(3)
    integer, intent(in) :: dim
    integer(i8) :: b(3)
    integer :: d

    b = 0
    do d = 1, dim
      b(d) = min(int((position(d) - origin(d)) / side, i8), cells(d) - 1)
    end do
    c = int(1 + b(1) + cells(1) * (b(2) + cells(2) * b(3)))
  end function cell_number

  subroutine scan_cells(i, x, h, kappa, origin, side, cells, dim, cell_start, members, buffer, used, count)
    integer, intent(in) :: i, dim
    real(dp), intent(in) :: x(:, :), h(:), kappa, origin(3), side
    integer(i8), intent(in) :: cells(3)
    integer, intent(in) :: cell_start(:), members(:)
    integer, allocatable, intent(inout) :: buffer(:)
    integer, intent(inout) :: used
    integer, intent(out) :: count
    integer(i8) :: b(3), lo(3), hi(3), bx, by, bz
    integer :: c, k, j, d
    real(dp) :: reach, r2

    b = 0
    do d = 1, dim
      b(d) = min(int((x(d, i) - origin(d)) / side, i8), cells(d) - 1)
    end do
    lo = max(b - 1, 0_i8)
    hi = min(b + 1, cells - 1)
    count = 0
    do bz = lo(3), hi(3)
      do by = lo(2), hi(2)
        do bx = lo(1), hi(1)
          c = int(1 + bx + cells(1) * (by + cells(2) * bz))
          do k = cell_start(c), cell_start(c + 1) - 1
            j = members(k)
            if (j == i) cycle
            reach = kappa * 0.5_dp * (h(i) + h(j))
            r2 = sum((x(1:dim, i) - x(1:dim, j))**2)
            if (r2 < reach * reach) then
              if (used == size(buffer)) call grow(buffer)
              used = used + 1
              buffer(used) = j
              count = count + 1
            end if
          end do
        end do
      end do
    end do
  end subroutine scan_cells


end module cell_list
