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
!> Local search (every step): candidates within the actual support kappa h_ij, with
!> h_ij = (h_i + h_j)/2, are the pairs.
module position_code
  use kinds, only: dp, i8
  use parallel_config, only: parallel_light, parallel_pairs
  use pair_list, only: pair_list_t, grow, set_rows
  use sorting, only: insertion_sort, radix_sort
  use kernel, only: pair_kernel_row
  implicit none
  private
  public :: code_grid_t, thread_buffer_t, compute_codes, sort_codes, build_candidates, candidates_to_pairs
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

  !> One thread's candidate rows during a global search, kept between searches: a fresh
  !> buffer each search costs more in page faults than the search itself at 1e6 particles.
  type :: thread_buffer_t
    integer, allocatable :: values(:)
  end type thread_buffer_t

  !> One thread's working space in build_candidates: a cursor into the sorted codes for each
  !> row offset (dy, dz), and the pool of one box: the particles of every row run the box's
  !> territory meets, positions copied side by side so that the distance tests vectorise.
  type :: box_pool_t
    integer(i8) :: reach(3) = 0              !< boxes reached along each axis
    integer, allocatable :: first(:), last(:)   !< cursors of each offset (dy, dz)
    integer :: n = 0                         !< particles in the pool
    integer :: own = 0                       !< pool place of the box's first particle
    integer, allocatable :: index(:), inside(:), inside_b(:), second(:)
    real(dp), allocatable :: x(:), y(:), z(:), half_support(:)
  end type box_pool_t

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
    grid%inverse_box = 1.0_dp / side
    grid%boxes = 1
    do d = 1, dim
      grid%boxes(d) = int((upper(d) - grid%origin(d)) / side, i8) + 1
    end do
    !$omp parallel do default(none) shared(x, grid, codes, dim) private(i, b) schedule(static) if(size(x, 2) >= parallel_light)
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
      call radix_sort(codes, order)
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
      if (used == sort_radix) call radix_sort(codes, order)
    end select
    call order_boxes_by_x(codes, order, x)
  end subroutine sort_codes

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

  !> Candidates of every particle: the particles within kappa h_ij + skin, found in the code
  !> runs of the boxes that the territory meets. x and codes are in the order sort_codes left
  !> them, so the particles of one box are consecutive and each row of boxes is sorted by x.
  !> Work goes box by box: the runs are found once per box, cut to the chord of the box's
  !> territory and copied into a pool that every particle of the box is tested against
  !> (fill_pool, keep_from_pool): one long vectorised loop a particle instead of a short loop
  !> per row, at the price of testing the particles the box's territory holds beyond the
  !> particle's own: about 320 tests a particle for 80 kept on a jittered lattice with
  !> h = 1.2 spacing, against 280 when each particle scanned its own rows, but at 2.5 times
  !> the speed. Each row offset (dy, dz) keeps a cursor into the box
  !> codes: the keys of one offset only grow from box to box in code order, so each search
  !> gallops forward from where the last one ended instead of bisecting the whole array. Each
  !> thread fills the rows of a contiguous range of boxes into its own buffer, so the lists are
  !> the same for any thread count; a candidate's place in its row follows the pool, which
  !> depends only on the box.
  subroutine build_candidates(x, h, codes, grid, kappa, skin, start, candidates, buffers)
    !$ use omp_lib, only: omp_get_thread_num, omp_get_num_threads, omp_get_max_threads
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

    max_threads = 1
    !$ max_threads = omp_get_max_threads()
    if (allocated(buffers)) then
      if (size(buffers) < max_threads) deallocate (buffers)
    end if
    if (.not. allocated(buffers)) allocate (buffers(max_threads))

    !$omp parallel default(none) shared(x, h, codes, grid, kappa, skin, h_max, slack, in_x_order, group_start, &
    !$omp box_code, n_groups, start, candidates, n, buffers, spare) &
    !$omp private(thread, threads, first_group, last_group, used, i, k) if(n >= parallel_pairs)
    thread = 0
    threads = 1
    !$ thread = omp_get_thread_num()
    !$ threads = omp_get_num_threads()
    first_group = 1 + int((int(n_groups, i8) * thread) / threads)
    last_group = int((int(n_groups, i8) * (thread + 1)) / threads)
    if (.not. allocated(buffers(thread + 1)%values)) allocate (buffers(thread + 1)%values(1024))
    used = 0
    call scan_groups(first_group, last_group, group_start, box_code, x, h, codes, grid, kappa, skin, h_max, &
      slack, in_x_order, start, buffers(thread + 1)%values, used)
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
  subroutine scan_groups(first_group, last_group, group_start, box_code, x, h, codes, grid, kappa, skin, h_max, &
      slack, in_x_order, start, buffer, used)
    integer, intent(in) :: first_group, last_group, group_start(:)
    integer(i8), intent(in) :: box_code(:)
    real(dp), intent(in) :: x(:, :), h(:), kappa, skin, h_max, slack
    logical, intent(in) :: in_x_order
    integer(i8), intent(in) :: codes(:)
    type(code_grid_t), intent(in) :: grid
    integer, intent(inout) :: start(:)
    integer, allocatable, intent(inout) :: buffer(:)
    integer, intent(inout) :: used
    type(box_pool_t) :: pool
    integer :: g

    call init_pool(pool, grid, kappa * h_max + skin)
    do g = first_group, last_group
      call fill_pool(g, group_start, box_code, x, h, codes, grid, kappa, skin, h_max, slack, in_x_order, pool)
      call keep_from_pool(g, group_start, x, h, kappa, skin, pool, start, buffer, used)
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
  subroutine fill_pool(g, group_start, box_code, x, h, codes, grid, kappa, skin, h_max, slack, in_x_order, pool)
    integer, intent(in) :: g, group_start(:)
    integer(i8), intent(in) :: box_code(:)   !< code of each box group
    real(dp), intent(in) :: x(:, :), h(:), kappa, skin, h_max, slack
    logical, intent(in) :: in_x_order
    integer(i8), intent(in) :: codes(:)
    type(code_grid_t), intent(in) :: grid
    type(box_pool_t), intent(inout) :: pool
    integer :: dim, offset, first, last, g_first, g_last, m, k, below, not_above, d
    integer(i8) :: box(3), lo_x, hi_x, by, bz, dy, dz, code_row, xlo, xhi
    real(dp) :: radius, lower(3), upper(3), gap2, chord, half_kappa, h_box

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
    pool%own = 0
    offset = 0
    do dz = -pool%reach(3), pool%reach(3)
      do dy = -pool%reach(2), pool%reach(2)
        offset = offset + 1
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
        m = pool%n
        if (dy == 0 .and. dz == 0 .and. first <= g_first .and. last >= g_first) pool%own = m + 1 + g_first - first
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
  !> order; start(i) = row length. Particles go two at a time: each pool entry is loaded once
  !> for both, and the two packing chains run side by side.
  subroutine keep_from_pool(g, group_start, x, h, kappa, skin, pool, start, buffer, used)
    integer, intent(in) :: g, group_start(:)
    real(dp), intent(in) :: x(:, :), h(:), kappa, skin
    type(box_pool_t), intent(inout) :: pool
    integer, intent(inout) :: start(:)
    integer, allocatable, intent(inout) :: buffer(:)
    integer, intent(inout) :: used
    integer :: i, dim, own, n, count_a, count_b
    real(dp) :: xa(3), xb(3)

    dim = size(x, 1)
    n = pool%n
    xa = 0.0_dp
    xb = 0.0_dp
    do i = group_start(g), group_start(g + 1) - 1, 2
      do while (used + 2 * n > size(buffer))
        call grow(buffer)
      end do
      own = 0
      if (pool%own > 0) own = pool%own + i - group_start(g)
      xa(1:dim) = x(1:dim, i)
      if (i + 1 < group_start(g + 1)) then
        xb(1:dim) = x(1:dim, i + 1)
        call keep_inside_two(n, pool%index, pool%x, pool%y, pool%z, pool%half_support, i, own, &
          xa, kappa * 0.5_dp * h(i) + skin, xb, kappa * 0.5_dp * h(i + 1) + skin, pool%inside, pool%inside_b, &
          buffer(used + 1:), pool%second, count_a, count_b)
        buffer(used + count_a + 1:used + count_a + count_b) = pool%second(1:count_b)
        start(i) = count_a
        start(i + 1) = count_b
        used = used + count_a + count_b
      else
        call keep_inside(n, pool%index, pool%x, pool%y, pool%z, pool%half_support, xa, &
          kappa * 0.5_dp * h(i) + skin, i, own, pool%inside, buffer(used + 1:), count_a)
        start(i) = count_a
        used = used + count_a
      end if
    end do
  end subroutine keep_from_pool

  !> The pool particles within particle i's territory (reach_ij = own_reach + half_support(j)),
  !> i itself (pool place own) left out, into kept(1:count). A vectorised pass marks them, a
  !> second packs them.
  subroutine keep_inside(n, index, px, py, pz, half_support, xi, own_reach, i, own, inside, kept, count)
    integer, intent(in) :: n, index(n), i, own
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
    call leave_out(n, index, i, own, inside)
    count = 0
    do k = 1, n
      kept(count + 1) = index(k)
      count = count + inside(k)
    end do
  end subroutine keep_inside

  !> keep_inside for particles i (at xa) and i + 1 (at xb, pool place own + 1) together.
  subroutine keep_inside_two(n, index, px, py, pz, half_support, i, own, xa, reach_a, xb, reach_b, &
      inside_a, inside_b, kept_a, kept_b, count_a, count_b)
    integer, intent(in) :: n, index(n), i, own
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
    call leave_out(n, index, i, own, inside_a)
    call leave_out(n, index, i + 1, merge(own + 1, 0, own > 0), inside_b)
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

  !> Particle i is in its own box's run, so in the pool (at place own when own > 0): the test
  !> keeps it, but it is not its own candidate.
  pure subroutine leave_out(n, index, i, own, inside)
    integer, intent(in) :: n, index(n), i, own
    integer, intent(inout) :: inside(n)
    logical :: found

    found = .false.
    if (own >= 1 .and. own <= n) found = index(own) == i
    if (found) then
      inside(own) = 0
    else
      where (index == i) inside = 0
    end if
  end subroutine leave_out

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

  !> Local search: the candidates inside the support kappa h_ij become the pair list.
  !> A filtering pass writes each row's survivors over the start of the row's slot in `kept`
  !> (laid out like the candidates, so rows never overlap and threads need no buffers);
  !> a copy pass then packs the rows into the pair list and evaluates the kernel of each pair
  !> (kernel_id > 0). `kept` is kept by the caller between steps.
  subroutine candidates_to_pairs(x, h, kappa, start, candidates, pairs, kernel_id, kept)
    real(dp), intent(in) :: x(:, :), h(:), kappa
    integer, intent(in) :: start(:), candidates(:)
    type(pair_list_t), intent(inout) :: pairs
    integer, intent(in) :: kernel_id   !< kernel for W_ij and its gradient; 0: the pairs alone
    integer, allocatable, intent(inout) :: kept(:)
    integer :: n, i, j, k, count, dim, first, longest
    integer, allocatable :: counts(:), inside(:)
    real(dp) :: reach, r2, half_kappa, xi(3)

    n = size(x, 2)
    dim = size(x, 1)
    allocate (counts(n))
    if (allocated(kept)) then
      if (size(kept) < start(n + 1) - 1) deallocate (kept)
    end if
    if (.not. allocated(kept)) allocate (kept(max(start(n + 1) - 1 + (start(n + 1) - 1) / 8, 1)))
    half_kappa = 0.5_dp * kappa
    xi = 0.0_dp
    ! Two passes a row: the distance tests, vectorised (gathers), mark the candidates inside;
    ! the marked ones are then packed, with no branch on the test.
    longest = 0
    do i = 1, n
      longest = max(longest, start(i + 1) - start(i))
    end do
    !$omp parallel default(none) shared(x, h, half_kappa, start, candidates, counts, n, dim, kept, longest) &
    !$omp private(i, j, k, count, reach, r2, xi, inside, first) if(n >= parallel_pairs)
    allocate (inside(longest))
    !$omp do schedule(static)
    do i = 1, n
      first = start(i)
      xi(1:dim) = x(1:dim, i)
      select case (dim)
      case (3)
        do k = 1, start(i + 1) - first
          j = candidates(first + k - 1)
          reach = half_kappa * (h(i) + h(j))
          r2 = (xi(1) - x(1, j))**2 + (xi(2) - x(2, j))**2 + (xi(3) - x(3, j))**2
          inside(k) = merge(1, 0, r2 < reach * reach)
        end do
      case (2)
        do k = 1, start(i + 1) - first
          j = candidates(first + k - 1)
          reach = half_kappa * (h(i) + h(j))
          r2 = (xi(1) - x(1, j))**2 + (xi(2) - x(2, j))**2
          inside(k) = merge(1, 0, r2 < reach * reach)
        end do
      case default
        do k = 1, start(i + 1) - first
          j = candidates(first + k - 1)
          reach = half_kappa * (h(i) + h(j))
          r2 = (xi(1) - x(1, j))**2
          inside(k) = merge(1, 0, r2 < reach * reach)
        end do
      end select
      count = first
      do k = 1, start(i + 1) - first
        kept(count) = candidates(first + k - 1)
        count = count + inside(k)
      end do
      counts(i) = count - first
    end do
    !$omp end do
    deallocate (inside)
    !$omp end parallel

    call set_rows(pairs, counts, dim)

    !$omp parallel do default(none) shared(x, h, start, pairs, n, dim, kernel_id, kept, counts) &
    !$omp private(i, j, k, first) schedule(static) if(n >= parallel_pairs)
    do i = 1, n
      first = pairs%start(i)
      pairs%neighbour(first:first + counts(i) - 1) = kept(start(i):start(i) + counts(i) - 1)
      if (kernel_id > 0) then
        do k = first, first + counts(i) - 1
          j = pairs%neighbour(k)
          pairs%w(k) = sum((x(1:dim, i) - x(1:dim, j))**2)
          pairs%gradient_factor(k) = 0.5_dp * (h(i) + h(j))
        end do
        call pair_kernel_row(kernel_id, dim, pairs%w(first:first + counts(i) - 1), &
          pairs%gradient_factor(first:first + counts(i) - 1))
      end if
    end do
    !$omp end parallel do
  end subroutine candidates_to_pairs

end module position_code
