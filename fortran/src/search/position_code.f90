!> The position-code neighbour search (Oldenburg & Nilsson 1994; thesis Paper A, "Contact
!> search algorithm").
!>
!> Global search: space is cut into cubic boxes of side b; a particle's position code packs its
!> box indices, code = bx + 2^21 by + 2^42 bz (21 bits an axis, counted from the bounding box,
!> so 2 million boxes an axis instead of the thesis's 1024). Codes are sorted (within a box by x)
!> and the particles reordered into that order. For each particle the boxes met by its expanded
!> territory (the support plus a skin h_t) form, for each (by, bz), one contiguous run of codes,
!> found by searching the sorted codes (the thesis bisects; build_candidates gallops from the
!> previous box's run); the particles in these runs within the territory are its candidates.
!> Each pair is a candidate once, of the particle earlier in code order: only the rows of boxes
!> after a box are searched. Local search (every step): candidates within the actual support
!> kappa h_ij, with h_ij = (h_i + h_j)/2, are the pairs, then written into both particles' rows.
module position_code
  use kinds, only: dp, i8
  use parallel_config, only: parallel_light, parallel_pairs, thread_share
  use pair_list, only: pair_list_t, grow, set_rows
  use sorting, only: insertion_sort, radix_sort
  use kernel, only: pair_kernel_row, pair_gradient_row
  implicit none
  private
  public :: code_grid_t, thread_buffer_t, local_scratch_t, compute_codes, sort_codes, build_candidates, candidates_to_pairs
  public :: make_grid, codes_on_grid, code_boxes
  public :: sort_auto, sort_insertion, sort_radix

  integer, parameter :: sort_auto = 1, sort_insertion = 2, sort_radix = 3
  integer, parameter :: axis_bits = 21
  integer(i8), parameter :: axis_span = 2_i8**axis_bits

  !> The box grid of the last global search.
  type :: code_grid_t
    integer :: dim = 1
    real(dp) :: origin(3) = 0.0_dp
    real(dp) :: box = 1.0_dp          !< box side b
    real(dp) :: inverse_box = 1.0_dp  !< 1 / b
    integer(i8) :: boxes(3) = 1       !< boxes per axis
  end type code_grid_t

  !> What a global search needs to know to draw each box's territory: the kernel support kappa
  !> (radius kappa h), the skin, the largest h, the rounding slack, whether boxes are in x
  !> order, and the box grid.
  type :: territory_t
    real(dp) :: kappa = 2.0_dp, skin = 0.0_dp, h_max = 0.0_dp, slack = 0.0_dp
    logical :: in_x_order = .true.
    type(code_grid_t) :: grid
  end type territory_t

  !> One thread's candidate rows during a global search, kept between searches: a fresh
  !> buffer each search costs more in page faults than the search itself at 1e6 particles.
  type :: thread_buffer_t
    integer, allocatable :: values(:)
  end type thread_buffer_t

  !> Scratch of the local search (candidates_to_pairs), kept by the caller from step to step:
  !> fresh arrays every step would be paid for in page faults.
  type :: local_scratch_t
    integer, allocatable :: kept(:)          !< each row's survivors, laid out like the candidates
    real(dp), allocatable :: distance2(:)    !< their squared distances (with the kernel only)
    integer, allocatable :: sources(:)       !< pair-list place of a lower entry's upper entry
    integer, allocatable :: upper(:), lower(:), spilled(:), row_max(:)   !< per row
  end type local_scratch_t

  !> One thread's working space in build_candidates: a cursor into the sorted codes for each
  !> row offset (dy, dz), and the pool of one box: the particles of every row run the box's
  !> territory meets, positions copied side by side so that the distance tests vectorise.
  type :: box_pool_t
    integer(i8) :: reach(3) = 0              !< boxes reached along each axis
    integer, allocatable :: first(:), last(:)   !< cursors of each offset (dy, dz)
    integer :: n = 0                         !< particles in the pool
    integer, allocatable :: index(:), inside(:), inside_b(:), second(:)
    real(dp), allocatable :: x(:), y(:), z(:), half_support(:)
  end type box_pool_t

contains

  !> Box grid over the bounding box and the position code of every particle.
  subroutine compute_codes(x, box, grid, codes)
    real(dp), intent(in) :: x(:, :), box
    type(code_grid_t), intent(out) :: grid
    integer(i8), intent(out) :: codes(:)
    integer :: dim
    real(dp) :: lower(3), upper(3)

    dim = size(x, 1)
    lower = 0.0_dp
    upper = 0.0_dp
    if (size(x, 2) > 0) then
      lower(1:dim) = minval(x, dim=2)
      upper(1:dim) = maxval(x, dim=2)
    end if
    grid = make_grid(lower, upper, box, dim)
    call codes_on_grid(x, grid, codes)
  end subroutine compute_codes

  !> The box grid over [lower, upper] with boxes of side `box` (larger where the domain would
  !> need more than 2^21 boxes an axis: still exact, only more candidates). An MPI run builds it
  !> from the global bounding box, so that every rank codes its particles alike.
  pure function make_grid(lower, upper, box, dim) result(grid)
    real(dp), intent(in) :: lower(3), upper(3), box
    integer, intent(in) :: dim
    type(code_grid_t) :: grid
    integer :: d
    real(dp) :: side

    grid%dim = dim
    grid%origin = 0.0_dp
    grid%origin(1:dim) = lower(1:dim)
    side = box
    do d = 1, dim
      side = max(side, (upper(d) - grid%origin(d)) / real(axis_span - 2, dp))
    end do
    grid%box = side
    grid%inverse_box = 1.0_dp / side
    grid%boxes = 1
    do d = 1, dim
      grid%boxes(d) = int((upper(d) - grid%origin(d)) / side, i8) + 1
    end do
  end function make_grid

  !> The position code of every particle on `grid`.
  subroutine codes_on_grid(x, grid, codes)
    real(dp), intent(in) :: x(:, :)
    type(code_grid_t), intent(in) :: grid
    integer(i8), intent(out) :: codes(:)
    integer :: i, dim
    integer(i8) :: b(3)

    dim = size(x, 1)
    !$omp parallel do default(none) shared(x, grid, codes, dim) private(i, b) schedule(static) if(size(x, 2) >= parallel_light)
    do i = 1, size(x, 2)
      b = 0
      b(1:dim) = box_index(x(1:dim, i), grid)
      codes(i) = b(1) + axis_span * (b(2) + axis_span * b(3))
    end do
    !$omp end parallel do
  end subroutine codes_on_grid

  !> The box indices (x, y, z; from 0) packed in a position code.
  pure function code_boxes(code) result(b)
    integer(i8), intent(in) :: code
    integer(i8) :: b(3)

    b(1) = iand(code, axis_span - 1_i8)
    b(2) = iand(shiftr(code, axis_bits), axis_span - 1_i8)
    b(3) = shiftr(code, 2 * axis_bits)
  end function code_boxes

  pure function box_index(position, grid) result(b)
    real(dp), intent(in) :: position(:)
    type(code_grid_t), intent(in) :: grid
    integer(i8) :: b(size(position))
    integer :: d

    do d = 1, size(position)
      b(d) = min(max(int((position(d) - grid%origin(d)) / grid%box, i8), 0_i8), grid%boxes(d) - 1)
    end do
  end function box_index

  !> Sort codes; order(k) is the particle that goes to place k. Within a box the particles go
  !> by x (the code's fastest axis), so that each row of boxes is sorted by x and
  !> build_candidates can cut a row's run at the exact ends of a territory's chord.
  !> `previous_sorted` says the particles are still in the order of the last sort, so insertion
  !> sort has nearly sorted input. `used` returns the sort that ran (sort_insertion or sort_radix).
  subroutine sort_codes(codes, order, method, previous_sorted, x, used)
    integer(i8), intent(inout) :: codes(:)
    integer, intent(out) :: order(:)
    integer, intent(in) :: method
    logical, intent(in) :: previous_sorted
    real(dp), intent(in) :: x(:, :)   !< positions in the order the codes were computed in
    integer, intent(out) :: used
    integer :: k, descents, dim
    logical :: completed

    dim = size(x, 1)
    order = [(k, k = 1, size(codes))]
    select case (method)
    case (sort_insertion)
      call insertion_sort(codes, order)
      used = sort_insertion
    case (sort_radix)
      call radix_sort_boxes(codes, order)
      used = sort_radix
    case default
      ! Insertion sort moves each out-of-place key past up to N^((d-1)/d) others (a box change
      ! along the slowest axis of the code): bench/search.py measured it up to 20x faster than
      ! radix under slow motion and far slower once most particles change boxes, with the
      ! crossover near 20 N^(1/d) descents. It also gives up after 8 N moves (radix takes over).
      used = sort_radix
      if (previous_sorted) then
        descents = 0
        do k = 2, size(codes)
          if (codes(k) < codes(k - 1)) descents = descents + 1
        end do
        if (real(descents, dp) <= 20.0_dp * real(size(codes), dp)**(1.0_dp / dim)) then
          call insertion_sort(codes, order, budget=8_i8 * size(codes) + 64_i8, completed=completed)
          if (completed) used = sort_insertion
        end if
      end if
      if (used == sort_radix) call radix_sort_boxes(codes, order)
    end select
    call order_boxes_by_x(codes, order, x)
  end subroutine sort_codes

  !> Radix sort of the codes by a dense box number, bx + nx (by + ny bz) with nx, ny the boxes
  !> in use along x and y: it orders the boxes as the codes do, in about 18 bits instead of
  !> the codes' 48 or more (two radix passes instead of five); order follows the moves.
  subroutine radix_sort_boxes(codes, order)
    integer(i8), intent(inout) :: codes(:)
    integer, intent(inout) :: order(:)
    integer(i8), allocatable :: dense(:)
    integer, allocatable :: moves(:)
    integer(i8) :: nx, ny
    integer :: k

    if (size(codes) < 2) return
    nx = maxval(iand(codes, axis_span - 1_i8)) + 1_i8
    ny = maxval(iand(shiftr(codes, axis_bits), axis_span - 1_i8)) + 1_i8
    allocate (dense(size(codes)))
    do k = 1, size(codes)
      dense(k) = iand(codes(k), axis_span - 1_i8) + nx * (iand(shiftr(codes(k), axis_bits), axis_span - 1_i8) &
        + ny * shiftr(codes(k), 2 * axis_bits))
    end do
    moves = [(k, k = 1, size(codes))]
    call radix_sort(dense, moves)
    codes = codes(moves)
    order = order(moves)
  end subroutine radix_sort_boxes

  !> Each run of equal codes (one box) put in ascending x by straight insertion: a box holds a
  !> handful of particles, and after a re-sort they are still nearly in x order. Stable, so
  !> equal x keep the order of the code sort. The keys are gathered first, in one pass whose
  !> loads do not wait on each other.
  subroutine order_boxes_by_x(codes, order, x)
    integer(i8), intent(in) :: codes(:)
    integer, intent(inout) :: order(:)
    real(dp), intent(in) :: x(:, :)
    real(dp), allocatable :: keys(:)
    integer :: k, j, moving
    real(dp) :: key

    allocate (keys(size(order)))
    do k = 1, size(order)
      keys(k) = x(1, order(k))
    end do
    do k = 2, size(codes)
      if (codes(k) /= codes(k - 1)) cycle
      if (keys(k - 1) <= keys(k)) cycle
      moving = order(k)
      key = keys(k)
      j = k - 1
      do while (j >= 1)
        if (codes(j) /= codes(k)) exit
        if (keys(j) <= key) exit
        order(j + 1) = order(j)
        keys(j + 1) = keys(j)
        j = j - 1
      end do
      order(j + 1) = moving
      keys(j + 1) = key
    end do
  end subroutine order_boxes_by_x

  !> Candidates of every particle: the particles later in code order within kappa h_ij + skin,
  !> found in the code runs of the boxes that the territory meets. x and codes are in the order
  !> sort_codes left them, so the particles of one box are consecutive and each row of boxes is
  !> sorted by x. Work goes box by box: the runs are found once per box, cut to the chord of
  !> the box's territory and copied into a pool that every particle of the box is tested
  !> against (fill_pool, keep_from_pool): one long vectorised loop a particle instead of a
  !> short loop per row. The pool holds the box's own particles and the rows after it (dz > 0,
  !> or dz = 0 and dy > 0, and the own row from the box on), so a particle is tested only
  !> against the pool places after its own: half the tests and half the list of a search that
  !> keeps both directions (measured at N = 1e6 on one thread: candidate lists 0.28 s against
  !> 0.50 s, the same boxes). Each row offset (dy, dz) keeps a cursor into the box
  !> codes: the keys of one offset only grow from box to box in code order, so each search
  !> gallops forward from where the last one ended instead of bisecting the whole array. Each
  !> thread fills the rows of a contiguous range of boxes into its own buffer, so the lists are
  !> the same for any thread count; a candidate's place in its row follows the pool, which
  !> depends only on the box.
  subroutine build_candidates(x, h, codes, grid, kappa, skin, start, candidates, buffers)
    !$ use omp_lib, only: omp_get_max_threads
    real(dp), intent(in) :: x(:, :), h(:), kappa, skin
    integer(i8), intent(in) :: codes(:)
    type(code_grid_t), intent(in) :: grid
    integer, allocatable, intent(inout) :: start(:), candidates(:)
    type(thread_buffer_t), allocatable, intent(inout) :: buffers(:)
    integer, allocatable :: group_start(:), spare(:)
    integer(i8), allocatable :: box_code(:)
    integer :: max_threads
    integer :: n, n_groups, i, g, thread, threads, first_group, last_group, used, k
    real(dp) :: h_max, slack
    logical :: in_x_order
    type(territory_t) :: territory

    n = size(x, 2)
    if (allocated(start)) deallocate (start)
    allocate (start(n + 1))
    start = 1
    if (.not. allocated(candidates)) allocate (candidates(0))
    if (n == 0) return
    h_max = maxval(h)

    ! Boxes in use: runs of equal codes.
    n_groups = 1
    do i = 2, n
      if (codes(i) /= codes(i - 1)) n_groups = n_groups + 1
    end do
    allocate (group_start(n_groups + 1))
    group_start(1) = 1
    g = 1
    do i = 2, n
      if (codes(i) /= codes(i - 1)) then
        g = g + 1
        group_start(g) = i
      end if
    end do
    group_start(n_groups + 1) = n + 1
    box_code = codes(group_start(1:n_groups))
    ! sort_codes leaves each box in x order; without it, rows are cut at whole boxes.
    in_x_order = .true.
    do i = 2, n
      if (codes(i) == codes(i - 1) .and. x(1, i) < x(1, i - 1)) in_x_order = .false.
    end do
    ! Rounding in the box bands and chords must not cut off a particle on a territory's edge:
    ! the territories are widened by a few ulps of the largest coordinate.
    slack = 64.0_dp * epsilon(1.0_dp) * (maxval(abs(grid%origin)) + grid%box * real(maxval(grid%boxes), dp))

    territory = territory_t(kappa=kappa, skin=skin, h_max=h_max, slack=slack, in_x_order=in_x_order, grid=grid)

    max_threads = 1
    !$ max_threads = omp_get_max_threads()
    if (allocated(buffers)) then
      if (size(buffers) < max_threads) deallocate (buffers)
    end if
    if (.not. allocated(buffers)) allocate (buffers(max_threads))

    !$omp parallel default(none) shared(x, h, codes, territory, group_start, &
    !$omp box_code, n_groups, start, candidates, n, buffers, spare) &
    !$omp private(thread, threads, first_group, last_group, used, i, k) if(n >= parallel_pairs)
    call thread_share(n_groups, first_group, last_group, thread, threads)
    if (.not. allocated(buffers(thread + 1)%values)) allocate (buffers(thread + 1)%values(1024))
    used = 0
    call scan_groups(first_group, last_group, group_start, box_code, x, h, codes, territory, start, &
      buffers(thread + 1)%values, used)
    !$omp barrier
    !$omp single
    ! start(i) holds row lengths so far: turn them into row starts.
    k = 1
    do i = 1, n
      used = start(i)
      start(i) = k
      k = k + used
    end do
    start(n + 1) = k
    if (threads == 1) then
      ! The one buffer holds the whole list in order: it becomes the list, and the old list
      ! the buffer of the next search (both keep their memory, no copy).
      call move_alloc(candidates, spare)
      call move_alloc(buffers(1)%values, candidates)
      call move_alloc(spare, buffers(1)%values)
    else if (size(candidates) < k - 1) then
      deallocate (candidates)
      allocate (candidates(k - 1 + (k - 1) / 8))   ! room to grow before the next reallocation
    end if
    !$omp end single
    if (last_group >= first_group .and. threads > 1) then
      k = start(group_start(first_group))
      used = start(group_start(last_group + 1)) - k
      candidates(k:k + used - 1) = buffers(thread + 1)%values(1:used)
    end if
    !$omp end parallel
  end subroutine build_candidates

  !> Candidates of box groups first_group..last_group (one thread's share), appended to buffer.
  subroutine scan_groups(first_group, last_group, group_start, box_code, x, h, codes, territory, start, buffer, used)
    integer, intent(in) :: first_group, last_group, group_start(:)
    integer(i8), intent(in) :: box_code(:)
    real(dp), intent(in) :: x(:, :), h(:)
    integer(i8), intent(in) :: codes(:)
    type(territory_t), intent(in) :: territory
    integer, intent(inout) :: start(:)
    integer, allocatable, intent(inout) :: buffer(:)
    integer, intent(inout) :: used
    type(box_pool_t) :: pool
    integer :: g

    call init_pool(pool, territory%grid, territory%kappa * territory%h_max + territory%skin)
    do g = first_group, last_group
      call fill_pool(g, group_start, box_code, x, h, codes, territory, pool)
      call keep_from_pool(g, group_start, x, h, territory%kappa, territory%skin, pool, start, buffer, used)
    end do
  end subroutine scan_groups

  !> Cursors for every row offset (dy, dz) a territory can reach (they only move forward, see
  !> build_candidates) and an empty pool.
  subroutine init_pool(pool, grid, radius)
    type(box_pool_t), intent(out) :: pool
    type(code_grid_t), intent(in) :: grid
    real(dp), intent(in) :: radius
    integer :: d, n_rows

    pool%reach = 0
    do d = 1, grid%dim
      pool%reach(d) = min(ceiling(radius / grid%box, i8), grid%boxes(d))
    end do
    n_rows = int((2 * pool%reach(2) + 1) * (2 * pool%reach(3) + 1))
    allocate (pool%first(n_rows), pool%last(n_rows))
    pool%first = 1
    pool%last = 0
    pool%n = 0
    allocate (pool%index(256), pool%inside(256), pool%inside_b(256), pool%second(256), pool%x(256), pool%y(256), &
      pool%z(256), pool%half_support(256))
  end subroutine init_pool

  !> The pool of box group g: for each row of boxes that the territory of the whole box can
  !> meet, the part of the row's code run within the territory's chord through the row. The
  !> territory of the box is the union of its particles' territories: from the box's extent
  !> (its particles' bounding box), with the largest radius among them.
  subroutine fill_pool(g, group_start, box_code, x, h, codes, territory, pool)
    integer, intent(in) :: g, group_start(:)
    integer(i8), intent(in) :: box_code(:)   !< code of each box group
    real(dp), intent(in) :: x(:, :), h(:)
    integer(i8), intent(in) :: codes(:)
    type(territory_t), intent(in) :: territory
    type(box_pool_t), intent(inout) :: pool
    integer :: dim, offset, first, last, g_first, g_last, m, k, below, not_above, d
    integer(i8) :: box(3), lo_x, hi_x, by, bz, dy, dz, code_row, xlo, xhi
    real(dp) :: radius, lower(3), upper(3), gap2, chord, half_kappa, h_box
    real(dp) :: kappa, skin, h_max, slack
    logical :: in_x_order

    kappa = territory%kappa
    skin = territory%skin
    h_max = territory%h_max
    slack = territory%slack
    in_x_order = territory%in_x_order
    associate (grid => territory%grid)
    dim = grid%dim
    half_kappa = kappa * 0.5_dp
    g_first = group_start(g)
    g_last = group_start(g + 1) - 1
    box(1) = iand(codes(g_first), axis_span - 1_i8)
    box(2) = iand(shiftr(codes(g_first), axis_bits), axis_span - 1_i8)
    box(3) = shiftr(codes(g_first), 2 * axis_bits)
    lo_x = max(box(1) - pool%reach(1), 0_i8)
    hi_x = min(box(1) + pool%reach(1), grid%boxes(1) - 1_i8)
    lower = 0.0_dp
    upper = 0.0_dp
    lower(1:dim) = x(1:dim, g_first)
    upper(1:dim) = x(1:dim, g_first)
    h_box = h(g_first)
    do k = g_first + 1, g_last
      do d = 1, dim
        lower(d) = min(lower(d), x(d, k))
        upper(d) = max(upper(d), x(d, k))
      end do
      h_box = max(h_box, h(k))
    end do
    radius = kappa * 0.5_dp * (h_box + h_max) + skin + slack
    pool%n = 0
    ! Half the rows: those whose codes come after the box's (dz > 0, or dz = 0 and dy >= 0),
    ! the box's own row first. Each pair is found once, from the particle earlier in code order.
    do dz = 0, pool%reach(3)
      do dy = -pool%reach(2), pool%reach(2)
        if (dz == 0 .and. dy < 0) cycle
        offset = int((dz + pool%reach(3)) * (2 * pool%reach(2) + 1) + dy + pool%reach(2)) + 1
        by = box(2) + dy
        bz = box(3) + dz
        if (by < 0 .or. by >= grid%boxes(2) .or. bz < 0 .or. bz >= grid%boxes(3)) cycle
        code_row = axis_span * (by + axis_span * bz)
        pool%first(offset) = gallop_lower_bound(box_code, lo_x + code_row, pool%first(offset))
        pool%last(offset) = max(gallop_lower_bound(box_code, hi_x + code_row + 1_i8, pool%last(offset) + 1) - 1, &
          pool%first(offset) - 1)
        if (pool%last(offset) < pool%first(offset)) cycle
        ! The territory's chord through this row: narrower in x for rows away from the box.
        gap2 = 0.0_dp
        if (dim >= 2) gap2 = band_gap(lower(2), upper(2), by, grid%origin(2), grid%box)**2
        if (dim >= 3) gap2 = gap2 + band_gap(lower(3), upper(3), bz, grid%origin(3), grid%box)**2
        if (gap2 >= radius * radius) cycle
        chord = sqrt(radius * radius - gap2)
        first = group_start(pool%first(offset))
        last = group_start(pool%last(offset) + 1) - 1
        if (in_x_order) then
          ! The row's run is sorted by x: cut it at the chord's ends.
          below = 0
          not_above = 0
          do k = first, last
            below = below + merge(1, 0, x(1, k) < lower(1) - chord)
            not_above = not_above + merge(1, 0, x(1, k) < upper(1) + chord)
          end do
          last = first + not_above - 1
          first = first + below
        else
          ! Only whole boxes within the chord (codes ascend with bx).
          xlo = axis_box(lower(1) - chord, 1, grid)
          xhi = axis_box(upper(1) + chord, 1, grid)
          do while (first <= last)
            if (iand(codes(first), axis_span - 1_i8) >= xlo) exit
            first = first + 1
          end do
          do while (last >= first)
            if (iand(codes(last), axis_span - 1_i8) <= xhi) exit
            last = last - 1
          end do
        end if
        ! In the own row only the box itself and the boxes after it: the pool starts with the
        ! box's own particles, particle i of the box at pool place i - g_first + 1.
        if (dy == 0 .and. dz == 0) first = g_first
        m = pool%n
        if (m + (last - first + 1) > size(pool%index)) call grow_pool(pool, m + (last - first + 1))
        ! One pass per row: the runs are short, so one loop beats five array copies.
        select case (dim)
        case (3)
          do k = first, last
            m = m + 1
            pool%index(m) = k
            pool%x(m) = x(1, k)
            pool%y(m) = x(2, k)
            pool%z(m) = x(3, k)
            pool%half_support(m) = half_kappa * h(k)
          end do
        case (2)
          do k = first, last
            m = m + 1
            pool%index(m) = k
            pool%x(m) = x(1, k)
            pool%y(m) = x(2, k)
            pool%z(m) = 0.0_dp
            pool%half_support(m) = half_kappa * h(k)
          end do
        case default
          do k = first, last
            m = m + 1
            pool%index(m) = k
            pool%x(m) = x(1, k)
            pool%y(m) = 0.0_dp
            pool%z(m) = 0.0_dp
            pool%half_support(m) = half_kappa * h(k)
          end do
        end select
        pool%n = m
      end do
    end do
    end associate
  end subroutine fill_pool

  !> Room for at least `needed` particles in the pool, keeping its contents.
  subroutine grow_pool(pool, needed)
    type(box_pool_t), intent(inout) :: pool
    integer, intent(in) :: needed
    integer :: capacity
    integer, allocatable :: ints(:)

    capacity = max(2 * size(pool%index), needed)
    allocate (ints(capacity))
    ints(1:pool%n) = pool%index(1:pool%n)
    call move_alloc(ints, pool%index)
    deallocate (pool%inside, pool%inside_b, pool%second)
    allocate (pool%inside(capacity), pool%inside_b(capacity), pool%second(capacity))
    call grow_kept(pool%x, pool%n, capacity)
    call grow_kept(pool%y, pool%n, capacity)
    call grow_kept(pool%z, pool%n, capacity)
    call grow_kept(pool%half_support, pool%n, capacity)
  end subroutine grow_pool

  !> Reallocate `values` to `capacity` entries, keeping the first `n`.
  subroutine grow_kept(values, n, capacity)
    real(dp), allocatable, intent(inout) :: values(:)
    integer, intent(in) :: n, capacity
    real(dp), allocatable :: grown(:)

    allocate (grown(capacity))
    grown(1:n) = values(1:n)
    call move_alloc(grown, values)
  end subroutine grow_kept

  !> Candidates of the particles of box group g from its pool, appended to buffer in pool
  !> order; start(i) = row length. Particle i, at pool place p, is tested against the places
  !> after p only: the pool holds the box's own particles first and then only particles later in
  !> code order, so each row keeps the candidates j > i. Particles go two at a time: each pool
  !> entry is loaded once for both, and the two packing chains run side by side.
  subroutine keep_from_pool(g, group_start, x, h, kappa, skin, pool, start, buffer, used)
    integer, intent(in) :: g, group_start(:)
    real(dp), intent(in) :: x(:, :), h(:), kappa, skin
    type(box_pool_t), intent(inout) :: pool
    integer, intent(inout) :: start(:)
    integer, allocatable, intent(inout) :: buffer(:)
    integer, intent(inout) :: used
    integer :: i, dim, place, n, count_a, count_b
    real(dp) :: xa(3), xb(3)

    dim = size(x, 1)
    n = pool%n
    xa = 0.0_dp
    xb = 0.0_dp
    do i = group_start(g), group_start(g + 1) - 1, 2
      do while (used + 2 * n > size(buffer))
        call grow(buffer)
      end do
      place = i - group_start(g) + 1
      xa(1:dim) = x(1:dim, i)
      if (i + 1 < group_start(g + 1)) then
        xb(1:dim) = x(1:dim, i + 1)
        call keep_inside_two(n - place, pool%index(place + 1:n), pool%x(place + 1:n), pool%y(place + 1:n), &
          pool%z(place + 1:n), pool%half_support(place + 1:n), xa, kappa * 0.5_dp * h(i) + skin, xb, &
          kappa * 0.5_dp * h(i + 1) + skin, pool%inside, pool%inside_b, buffer(used + 1:), pool%second, &
          count_a, count_b)
        buffer(used + count_a + 1:used + count_a + count_b) = pool%second(1:count_b)
        start(i) = count_a
        start(i + 1) = count_b
        used = used + count_a + count_b
      else
        call keep_inside(n - place, pool%index(place + 1:n), pool%x(place + 1:n), pool%y(place + 1:n), &
          pool%z(place + 1:n), pool%half_support(place + 1:n), xa, kappa * 0.5_dp * h(i) + skin, pool%inside, &
          buffer(used + 1:), count_a)
        start(i) = count_a
        used = used + count_a
      end if
    end do
  end subroutine keep_from_pool

  !> The pool entries within a particle's territory (reach_ij = own_reach + half_support(j)),
  !> into kept(1:count). A vectorised pass marks them, a second packs them.
  subroutine keep_inside(n, index, px, py, pz, half_support, xi, own_reach, inside, kept, count)
    integer, intent(in) :: n, index(n)
    real(dp), intent(in) :: px(n), py(n), pz(n), half_support(n), xi(3), own_reach
    integer, intent(out) :: inside(n)
    integer, intent(out) :: kept(n)
    integer, intent(out) :: count
    integer :: k
    real(dp) :: reach, r2

    do k = 1, n
      reach = own_reach + half_support(k)
      r2 = (xi(1) - px(k))**2 + (xi(2) - py(k))**2 + (xi(3) - pz(k))**2
      inside(k) = merge(1, 0, r2 < reach * reach)
    end do
    count = 0
    do k = 1, n
      kept(count + 1) = index(k)
      count = count + inside(k)
    end do
  end subroutine keep_inside

  !> keep_inside for two particles side by side: a (at xa) and b (at xb), where b is entry 1
  !> of the entries given (so not its own candidate).
  subroutine keep_inside_two(n, index, px, py, pz, half_support, xa, reach_a, xb, reach_b, &
      inside_a, inside_b, kept_a, kept_b, count_a, count_b)
    integer, intent(in) :: n, index(n)
    real(dp), intent(in) :: px(n), py(n), pz(n), half_support(n), xa(3), reach_a, xb(3), reach_b
    integer, intent(out) :: inside_a(n), inside_b(n)
    integer, intent(out) :: kept_a(n), kept_b(n)
    integer, intent(out) :: count_a, count_b
    integer :: k, j
    real(dp) :: reach, r2

    do k = 1, n
      reach = reach_a + half_support(k)
      r2 = (xa(1) - px(k))**2 + (xa(2) - py(k))**2 + (xa(3) - pz(k))**2
      inside_a(k) = merge(1, 0, r2 < reach * reach)
      reach = reach_b + half_support(k)
      r2 = (xb(1) - px(k))**2 + (xb(2) - py(k))**2 + (xb(3) - pz(k))**2
      inside_b(k) = merge(1, 0, r2 < reach * reach)
    end do
    inside_b(1) = 0
    count_a = 0
    count_b = 0
    do k = 1, n
      j = index(k)
      kept_a(count_a + 1) = j
      kept_b(count_b + 1) = j
      count_a = count_a + inside_a(k)
      count_b = count_b + inside_b(k)
    end do
  end subroutine keep_inside_two

  !> First index k >= from with codes(k) >= key (size + 1 if none), given codes(from - 1) < key:
  !> steps of 1, 2, 4, ... from `from`, then bisection of the last step. Cost log2 of the
  !> distance moved, not of the array.
  pure integer function gallop_lower_bound(codes, key, from) result(first)
    integer(i8), intent(in) :: codes(:)
    integer(i8), intent(in) :: key
    integer, intent(in) :: from
    integer :: lo, hi, mid, step, n

    n = size(codes)
    first = max(from, 1)
    if (first > n) then
      first = n + 1
      return
    end if
    if (codes(first) >= key) return
    ! codes(lo) < key; find hi with codes(hi) >= key or hi = n + 1.
    lo = first
    step = 1
    do
      hi = lo + step
      if (hi > n) then
        hi = n + 1
        exit
      end if
      if (codes(hi) >= key) exit
      lo = hi
      step = 2 * step
    end do
    do while (hi - lo > 1)
      mid = lo + (hi - lo) / 2
      if (codes(mid) < key) then
        lo = mid
      else
        hi = mid
      end if
    end do
    first = hi
  end function gallop_lower_bound

  !> Box number of coordinate c along axis d, clamped to the grid.
  pure integer(i8) function axis_box(c, d, grid) result(b)
    real(dp), intent(in) :: c
    integer, intent(in) :: d
    type(code_grid_t), intent(in) :: grid

    b = min(max(int((c - grid%origin(d)) * grid%inverse_box, i8), 0_i8), grid%boxes(d) - 1)
  end function axis_box

  !> Distance between the interval [lower, upper] and box number b along one axis (0 if they
  !> overlap).
  pure real(dp) function band_gap(lower, upper, b, origin, box) result(gap)
    real(dp), intent(in) :: lower, upper, origin, box
    integer(i8), intent(in) :: b
    real(dp) :: band

    band = origin + real(b, dp) * box
    gap = max(band - upper, lower - (band + box), 0.0_dp)
  end function band_gap

  !> Local search: the candidates inside the support kappa h_ij become the pair list. The
  !> candidate rows hold each pair once (j > i); the pair list holds it from both sides, row i
  !> being its neighbours j < i in ascending j, then its neighbours j > i in candidate order.
  !> A filtering pass writes each row's survivors (and, for the kernel, their squared
  !> distances) over the start of the row's slot in the scratch, laid out like the candidates,
  !> so rows never overlap and threads need no buffers; a copy pass puts them in the upper part
  !> of their rows and evaluates the kernel (kernel_id > 0) once per pair; a mirror pass writes
  !> each pair into the lower part of the other row, whose kernel values are then gathered
  !> from the pair's upper entry. Counting and mirroring go by ranges of the receiving rows,
  !> one range a thread, each scanning in ascending order the rows that can reach it, so the
  !> list is the same for any thread count.
  subroutine candidates_to_pairs(x, h, kappa, start, candidates, pairs, kernel_id, scratch, values)
    real(dp), intent(in) :: x(:, :), h(:), kappa
    integer, intent(in) :: start(:), candidates(:)
    type(pair_list_t), intent(inout) :: pairs
    integer, intent(in) :: kernel_id   !< kernel for W_ij and its gradient; 0: the pairs alone
    type(local_scratch_t), intent(inout) :: scratch
    logical, intent(in) :: values      !< W_ij too (else the gradient factors alone; pair_list)
    integer :: n, i, dim, longest, n_candidates
    logical :: uniform_h, with_kernel

    n = size(x, 2)
    dim = size(x, 1)
    n_candidates = start(n + 1) - 1
    with_kernel = kernel_id > 0
    call prepare_scratch(scratch, n, n_candidates, with_kernel)
    uniform_h = .true.
    if (n > 0) uniform_h = minval(h) == maxval(h)
    longest = 0
    do i = 1, n
      longest = max(longest, start(i + 1) - start(i))
    end do
    call filter_rows(x, h, 0.5_dp * kappa, start, candidates, longest, uniform_h, with_kernel, scratch%kept, &
      scratch%distance2, scratch%upper, scratch%lower, scratch%spilled, scratch%row_max)
    call set_rows(pairs, scratch%upper + scratch%spilled + scratch%lower, dim, values .and. with_kernel)
    if (with_kernel) then
      if (size(scratch%sources) < pairs%n_entries) then
        deallocate (scratch%sources)
        allocate (scratch%sources(pairs%n_entries + pairs%n_entries / 8))
      end if
    end if
    call fill_rows(h, dim, start, kernel_id, uniform_h, with_kernel, values, scratch%kept, scratch%distance2, &
      scratch%upper, scratch%lower, scratch%spilled, scratch%row_max, scratch%sources, pairs)
  end subroutine candidates_to_pairs

  !> The filtering pass of candidates_to_pairs: each row's candidates inside the support, packed
  !> into kept (with squared distances when with_kernel) in the row's own slot; upper(i) = how
  !> many, row_max(i) = the largest, lower(j) + spilled(j) = how many rows before j hold j
  !> (spilled: rows of earlier threads). Two passes a row: the distance tests, vectorised
  !> (gathers), mark the candidates inside; the marked ones are then packed, with no branch on
  !> the test.
  subroutine filter_rows(x, h, half_kappa, start, candidates, longest, uniform_h, with_kernel, kept, distance2, upper, &
      lower, spilled, row_max)
    real(dp), intent(in) :: x(:, :), h(:), half_kappa
    integer, intent(in) :: start(:), candidates(:), longest
    logical, intent(in) :: uniform_h, with_kernel
    integer, intent(inout) :: kept(:)
    real(dp), intent(inout) :: distance2(:)
    integer, intent(out) :: upper(:), lower(:), spilled(:), row_max(:)
    integer :: n, dim, i, j, k, count, first, farthest, row_first, row_last, scan_first
    integer, allocatable :: inside(:)
    real(dp), allocatable :: row_r2(:)
    real(dp) :: reach, r2, xi(3)

    n = size(x, 2)
    dim = size(x, 1)
    xi = 0.0_dp
    !$omp parallel default(none) shared(x, h, half_kappa, start, candidates, upper, lower, spilled, row_max, n, dim, &
    !$omp kept, distance2, longest, uniform_h, with_kernel) private(i, j, k, count, reach, r2, xi, inside, row_r2, &
    !$omp first, farthest, row_first, row_last, scan_first) if(n >= parallel_pairs)
    allocate (inside(longest), row_r2(longest))
    ! Each thread filters the rows it also receives mirrored pairs for, and counts the pairs
    ! its rows send to later rows of its own range on the way (they are in cache).
    call thread_share(n, row_first, row_last)
    lower(row_first:row_last) = 0
    do i = row_first, row_last
      first = start(i)
      xi(1:dim) = x(1:dim, i)
      select case (dim)
      case (3)
        if (uniform_h) then
          ! The same support for every pair, as h(j) = h(i): one gather fewer a candidate.
          reach = half_kappa * (h(i) + h(i))
          do k = 1, start(i + 1) - first
            j = candidates(first + k - 1)
            r2 = (xi(1) - x(1, j))**2 + (xi(2) - x(2, j))**2 + (xi(3) - x(3, j))**2
            row_r2(k) = r2
            inside(k) = merge(1, 0, r2 < reach * reach)
          end do
        else
          do k = 1, start(i + 1) - first
            j = candidates(first + k - 1)
            reach = half_kappa * (h(i) + h(j))
            r2 = (xi(1) - x(1, j))**2 + (xi(2) - x(2, j))**2 + (xi(3) - x(3, j))**2
            row_r2(k) = r2
            inside(k) = merge(1, 0, r2 < reach * reach)
          end do
        end if
      case (2)
        do k = 1, start(i + 1) - first
          j = candidates(first + k - 1)
          reach = half_kappa * (h(i) + h(j))
          r2 = (xi(1) - x(1, j))**2 + (xi(2) - x(2, j))**2
          row_r2(k) = r2
          inside(k) = merge(1, 0, r2 < reach * reach)
        end do
      case default
        do k = 1, start(i + 1) - first
          j = candidates(first + k - 1)
          reach = half_kappa * (h(i) + h(j))
          r2 = (xi(1) - x(1, j))**2
          row_r2(k) = r2
          inside(k) = merge(1, 0, r2 < reach * reach)
        end do
      end select
      count = first
      farthest = 0
      if (with_kernel) then
        do k = 1, start(i + 1) - first
          j = candidates(first + k - 1)
          kept(count) = j
          distance2(count) = row_r2(k)
          count = count + inside(k)
          farthest = max(farthest, inside(k) * j)
        end do
      else
        do k = 1, start(i + 1) - first
          j = candidates(first + k - 1)
          kept(count) = j
          count = count + inside(k)
          farthest = max(farthest, inside(k) * j)
        end do
      end if
      upper(i) = count - first
      row_max(i) = farthest
      do k = first, count - 1
        j = kept(k)
        if (j <= row_last) lower(j) = lower(j) + 1
      end do
    end do
    deallocate (inside, row_r2)
    !$omp barrier
    ! The pairs that earlier threads' rows send into this range: they go first in their rows.
    scan_first = first_sender(row_max, row_first)
    spilled(row_first:row_last) = 0
    do i = scan_first, row_first - 1
      do k = start(i), start(i) + upper(i) - 1
        j = kept(k)
        if (j >= row_first .and. j <= row_last) spilled(j) = spilled(j) + 1
      end do
    end do
    !$omp end parallel
  end subroutine filter_rows

  !> The copy and mirror passes of candidates_to_pairs (see there), into the pair list whose
  !> rows set_rows has laid out.
  subroutine fill_rows(h, dim, start, kernel_id, uniform_h, with_kernel, values, kept, distance2, upper, lower, &
      spilled, row_max, sources, pairs)
    real(dp), intent(in) :: h(:)
    integer, intent(in) :: dim, start(:), kernel_id, kept(:), upper(:), row_max(:)
    logical, intent(in) :: uniform_h, with_kernel, values
    ! contiguous: its row slices go to pair_gradient_row without a temporary copy a row
    real(dp), contiguous, intent(in) :: distance2(:)
    integer, intent(inout) :: lower(:), spilled(:), sources(:)
    type(pair_list_t), intent(inout) :: pairs
    integer :: n, i, j, k, first, row_first, row_last, scan_first, target

    n = size(h)
    ! Row i's upper part (with its kernel values), mirrored at once into the lower parts of
    ! this thread's rows (lower and spilled become the rows' cursors); after a barrier, the
    ! pairs of earlier threads' rows that fall in this range. Row j's lower part thus holds i
    ! in ascending order whatever the thread count.
    !$omp parallel default(none) shared(h, start, pairs, n, dim, kernel_id, kept, distance2, upper, lower, spilled, &
    !$omp row_max, sources, with_kernel, uniform_h, values) private(i, j, k, first, row_first, row_last, scan_first, &
    !$omp target) &
    !$omp if(n >= parallel_pairs)
    call thread_share(n, row_first, row_last)
    do i = row_first, row_last
      lower(i) = pairs%start(i) + spilled(i)
      spilled(i) = pairs%start(i)
    end do
    do i = row_first, row_last
      first = pairs%start(i + 1) - upper(i)
      pairs%neighbour(first:first + upper(i) - 1) = kept(start(i):start(i) + upper(i) - 1)
      if (with_kernel) then
        if (uniform_h) then
          pairs%gradient_factor(first:first + upper(i) - 1) = h(i)
        else
          do k = first, first + upper(i) - 1
            pairs%gradient_factor(k) = 0.5_dp * (h(i) + h(pairs%neighbour(k)))
          end do
        end if
        if (values) then
          pairs%w(first:first + upper(i) - 1) = distance2(start(i):start(i) + upper(i) - 1)
          call pair_kernel_row(kernel_id, dim, pairs%w(first:first + upper(i) - 1), &
            pairs%gradient_factor(first:first + upper(i) - 1))
        else
          call pair_gradient_row(kernel_id, dim, distance2(start(i):start(i) + upper(i) - 1), &
            pairs%gradient_factor(first:first + upper(i) - 1))
        end if
      end if
      call mirror_row(i, first, first + upper(i) - 1, row_first, row_last, with_kernel, lower, pairs%neighbour, &
        sources)
    end do
    !$omp barrier
    scan_first = first_sender(row_max, row_first)
    do i = scan_first, row_first - 1
      call mirror_row(i, pairs%start(i + 1) - upper(i), pairs%start(i + 1) - 1, row_first, row_last, with_kernel, &
        spilled, pairs%neighbour, sources)
    end do
    if (with_kernel) then
      ! The lower parts' kernel values, gathered row by row from their pairs' upper entries:
      ! scattered stores of three arrays in the mirror cost more than these loads.
      !$omp barrier
      if (values) then
        do j = row_first, row_last
          do target = pairs%start(j), pairs%start(j + 1) - upper(j) - 1
            pairs%w(target) = pairs%w(sources(target))
            pairs%gradient_factor(target) = pairs%gradient_factor(sources(target))
          end do
        end do
      else
        do j = row_first, row_last
          do target = pairs%start(j), pairs%start(j + 1) - upper(j) - 1
            pairs%gradient_factor(target) = pairs%gradient_factor(sources(target))
          end do
        end do
      end if
    end if
    !$omp end parallel
  end subroutine fill_rows

  !> Room in the scratch for n particles and n_candidates candidates (squared distances only
  !> with the kernel); kept from step to step, grown by 1/8 more than needed.
  subroutine prepare_scratch(scratch, n, n_candidates, with_kernel)
    type(local_scratch_t), intent(inout) :: scratch
    integer, intent(in) :: n, n_candidates
    logical, intent(in) :: with_kernel
    integer :: capacity

    capacity = max(n_candidates + n_candidates / 8, 1)
    if (allocated(scratch%upper)) then
      if (size(scratch%upper) /= n) deallocate (scratch%upper, scratch%lower, scratch%spilled, scratch%row_max)
    end if
    if (.not. allocated(scratch%upper)) allocate (scratch%upper(n), scratch%lower(n), scratch%spilled(n), &
      scratch%row_max(n))
    if (allocated(scratch%kept)) then
      if (size(scratch%kept) < n_candidates) deallocate (scratch%kept)
    end if
    if (.not. allocated(scratch%kept)) allocate (scratch%kept(capacity))
    if (allocated(scratch%distance2)) then
      if (with_kernel .and. size(scratch%distance2) < n_candidates) deallocate (scratch%distance2)
    end if
    if (.not. allocated(scratch%distance2)) allocate (scratch%distance2(merge(capacity, 1, with_kernel)))
    if (.not. allocated(scratch%sources)) allocate (scratch%sources(1))
  end subroutine prepare_scratch

  !> Row i's upper entries source_first..source_last whose neighbour j is one of the rows
  !> row_first..row_last: i written into row j's lower part at cursor(j), which moves on, and
  !> (with the kernel) the entry it came from into sources.
  pure subroutine mirror_row(i, source_first, source_last, row_first, row_last, with_kernel, cursor, neighbour, &
      sources)
    integer, intent(in) :: i, source_first, source_last, row_first, row_last
    logical, intent(in) :: with_kernel
    integer, intent(inout) :: cursor(:), neighbour(:), sources(:)
    integer :: source, j, target

    do source = source_first, source_last
      j = neighbour(source)
      if (j < row_first .or. j > row_last) cycle
      target = cursor(j)
      cursor(j) = target + 1
      neighbour(target) = i
      if (with_kernel) sources(target) = source
    end do
  end subroutine mirror_row

  !> The first row that sends a pair into rows row_first onward: the first whose largest
  !> neighbour reaches row_first (row_max(i) = largest j > i kept in row i, 0 if none);
  !> row_first if no earlier row does.
  pure integer function first_sender(row_max, row_first) result(first)
    integer, intent(in) :: row_max(:), row_first
    integer :: i

    first = row_first
    do i = 1, row_first - 1
      if (row_max(i) >= row_first) then
        first = i
        exit
      end if
    end do
  end function first_sender

end module position_code
