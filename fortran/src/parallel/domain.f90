!> Domain decomposition of an MPI run. Each rank owns the particles of one contiguous range of
!> a Morton order of the position-code boxes (box indices interleaved bit by bit), which keeps
!> a rank's particles in a compact block of space; its halo holds copies of the remote particles
!> within one territory radius (kappa h_max + skin) of the bounding box of its own, so every
!> pair of an owned particle is in its own list until the next global search.
!>
!> Local storage (owned and halo together) is in the serial order of the position code (thesis
!> Paper A's sort key: box code, then x within a box, then the previous order): each particle
!> carries its place in that global order, found at every global search by a distributed sort
!> (ranges of the serial key first, then the Morton ranges). A particle's pair row then holds
!> its neighbours in the serial order, and every sum of an owned particle is the serial one,
!> bit for bit. Halo particles are kept exact copies of their owners: local updates (kick,
!> drift, return mapping) act on them alike, and every field a pair pass writes is copied again
!> from the owners after the pass (domain_refresh). Fields travel as the field registry lists
!> them (particle_fields: pack_particles).
module domain
  use kinds, only: dp, i8
  use comm, only: comm_rank, comm_size, comm_active, comm_min, comm_max, comm_allgather, comm_alltoall, &
    comm_alltoallv, comm_exchange, comm_gatherv, comm_time
  use particles, only: particles_t
  use particle_fields, only: allocate_like, particle_width, pack_particles, unpack_particles, reorder_particles
  use kernel, only: kernel_support
  use position_code, only: make_grid, codes_on_grid, code_boxes, sort_codes, sort_insertion, sort_radix
  use neighbour_search, only: search_state_t, search_settings_t, box_side, fastest, interval_for_speed
  implicit none
  private
  public :: domain_t, domain_start, domain_global_search, domain_refresh, domain_gather, domain_after_keep

  integer, parameter :: samples_per_rank = 64

  !> A sort key: a code (position code or Morton key), then x, then a place in an order.
  type :: keys_t
    integer(i8), allocatable :: code(:), previous(:)
    real(dp), allocatable :: x(:)
  end type keys_t

  type :: domain_t
    logical, allocatable :: owned(:)             !< local particle i is this rank's own
    integer(i8), allocatable :: place(:)         !< its place in the global serial order
    integer, allocatable :: send_list(:)         !< local places sent to each rank, rank by rank
    integer, allocatable :: send_counts(:)       !< (ranks) particles sent to each rank
    integer, allocatable :: receive_list(:)      !< local places of the halo, rank by rank
    integer, allocatable :: receive_counts(:)    !< (ranks) halo particles from each rank
    integer :: halo = 0                          !< halo particles held
    real(dp) :: exchange_seconds = 0.0_dp        !< halo refreshes
    real(dp) :: migration_seconds = 0.0_dp       !< global searches' sort, migration, halo build
    !> the cut keys of the Morton ranges: rank r owns the keys after cut r and up to cut r + 1
    type(keys_t) :: cuts
    logical :: has_cuts = .false.
    real(dp) :: threshold = 0.1_dp               !< work imbalance that cuts the ranges again
    integer :: rebalances = 0                    !< times the ranges were cut
  end type domain_t

contains

  !> Before the first search: rank r keeps the r-th of `ranks` equal blocks of the set as
  !> created (every rank created the whole set from the case).
  subroutine domain_start(dom, p, threshold)
    type(domain_t), intent(out) :: dom
    type(particles_t), intent(inout) :: p
    real(dp), intent(in) :: threshold
    integer :: first, last, n_ranks, rank, k

    n_ranks = comm_size()
    rank = comm_rank()
    first = int((int(p%n, i8) * rank) / n_ranks) + 1
    last = int((int(p%n, i8) * (rank + 1)) / n_ranks)
    call keep_range(p, first, last)
    allocate (dom%owned(p%n))
    dom%owned = .true.
    dom%place = [(int(first, i8) + k - 1, k = 1, p%n)]
    allocate (dom%send_list(0), dom%receive_list(0), dom%send_counts(n_ranks), dom%receive_counts(n_ranks))
    dom%send_counts = 0
    dom%receive_counts = 0
    dom%threshold = threshold
  end subroutine domain_start

  !> After a removal on this rank (keep: the particles that stay).
  subroutine domain_after_keep(dom, keep)
    type(domain_t), intent(inout) :: dom
    logical, intent(in) :: keep(:)

    dom%owned = pack(dom%owned, keep)
    dom%place = pack(dom%place, keep)
  end subroutine domain_after_keep

  !> The global search of an MPI run: drop the halo, code the owned particles on the global
  !> grid and sort them, find every particle's place in the global serial order (by ranges of
  !> that order), hand each to the owner of its Morton range, build the halo, and leave the
  !> search state as search_prepare would (codes of every local particle, grid, skin, interval).
  !> `work` is each local particle's cost (its pairs and itself, from the last pair list).
  subroutine domain_global_search(dom, state, settings, p, dt, work)
    type(domain_t), intent(inout) :: dom
    type(search_state_t), intent(inout) :: state
    type(search_settings_t), intent(in) :: settings
    type(particles_t), intent(inout) :: p
    real(dp), intent(in) :: dt, work(:)
    type(keys_t) :: keys, morton
    real(dp), allocatable :: owned_work(:)
    integer, allocatable :: order(:)
    integer :: used, k
    integer(i8) :: offset
    real(dp) :: h_max, kappa, lower(3), upper(3), box, t0

    t0 = comm_time()
    owned_work = pack(work, dom%owned)
    keys%previous = pack(dom%place, dom%owned)
    call reorder_particles(p, pack([(k, k = 1, p%n)], dom%owned))
    p%n = size(keys%previous)
    kappa = kernel_support(settings%kernel)
    h_max = 0.0_dp
    if (p%n > 0) h_max = maxval(p%h)
    h_max = comm_max(h_max)
    call global_bounds(p, lower, upper)
    box = box_side(settings%box_factor, kappa, settings%skin_factor, h_max)
    state%grid = make_grid(lower, upper, box, p%dim)
    ! the owned particles are in the previous serial order: a stable sort by code (then x)
    allocate (keys%code(p%n), order(p%n))
    call codes_on_grid(p%x, state%grid, keys%code)
    call sort_codes(keys%code, order, settings%sort, state%sorted_before .and. state%valid, p%x, used)
    if (used == sort_insertion) state%insertion_sorts = state%insertion_sorts + 1
    if (used == sort_radix) state%radix_sorts = state%radix_sorts + 1
    call reorder_particles(p, order)
    keys%previous = keys%previous(order)
    keys%x = p%x(1, :)
    owned_work = owned_work(order)
    ! ranges of the serial order (equal counts) give each particle its new serial place
    call migrate(p, keys, splitters(keys, [(1.0_dp, k = 1, p%n)]), owned_work)
    offset = exclusive_offset(p%n)
    morton%previous = offset + [(int(k, i8), k = 1, p%n)]
    ! then the Morton ranges, cut for equal work
    allocate (morton%code(p%n))
    do k = 1, p%n
      morton%code(k) = morton_key(code_boxes(keys%code(k)))
    end do
    morton%x = keys%x
    order = key_order(morton)
    call reorder_particles(p, order)
    call reorder_keys(morton, order)
    owned_work = owned_work(order)
    call choose_cuts(dom, morton, owned_work)
    call migrate(p, morton, dom%cuts, owned_work)
    call build_halo(dom, p, morton%previous, kappa * h_max + settings%skin_factor * h_max, morton)
    if (allocated(state%codes)) deallocate (state%codes)
    allocate (state%codes(p%n))
    call codes_on_grid(p%x, state%grid, state%codes)
    state%sorted_before = .true.
    state%skin = settings%skin_factor * h_max
    state%steps_allowed = interval_for_speed(state%skin, comm_max(fastest(p%v)), dt)
    state%global_searches = state%global_searches + 1
    state%valid = .false.
    dom%migration_seconds = dom%migration_seconds + (comm_time() - t0)
  end subroutine domain_global_search

  !> Copy the `selected` fields (particle_fields: field_selection) of the halo particles from
  !> their owners again: the fields a pair pass wrote for every local particle, the halo's from
  !> rows it does not have. Fields that only local updates write stay exact copies by
  !> themselves (the same update of the same values).
  subroutine domain_refresh(dom, p, selected)
    type(domain_t), intent(inout) :: dom
    type(particles_t), intent(inout) :: p
    logical, intent(in) :: selected(:)
    real(dp), allocatable :: send(:), received(:)
    real(dp) :: t0
    integer :: width

    if (.not. comm_active()) return
    t0 = comm_time()
    width = particle_width(p, selected)
    call pack_by_rank(p, dom%send_list, dom%send_counts, send, selected)
    allocate (received(width * sum(dom%receive_counts)))
    call comm_exchange(send, width * dom%send_counts, received, width * dom%receive_counts)
    call unpack_by_rank(p, dom%receive_list, dom%receive_counts, received, width, selected)
    dom%exchange_seconds = dom%exchange_seconds + (comm_time() - t0)
  end subroutine domain_refresh

  !> Rank 0 receives every rank's owned particles, rank after rank; the other ranks get an
  !> empty set. Frames are written from it in id order (one file in the serial layout).
  subroutine domain_gather(dom, p, full)
    type(domain_t), intent(in) :: dom
    type(particles_t), intent(inout) :: p
    type(particles_t), intent(out) :: full
    real(dp), allocatable :: send(:), gathered(:)
    integer, allocatable :: counts(:, :)
    integer :: r, width, at, first
    integer :: k

    call pack_particles(p, pack([(k, k = 1, p%n)], dom%owned), send)
    call comm_gatherv(send, gathered)
    call comm_allgather([count(dom%owned)], counts)
    width = particle_width(p)
    if (comm_rank() /= 0) then
      call allocate_like(full, p, 0)
      return
    end if
    call allocate_like(full, p, sum(counts(1, :)))
    at = 1
    first = 1
    do r = 1, size(counts, 2)
      call unpack_particles(full, first, counts(1, r), gathered(at:at + width * counts(1, r) - 1))
      at = at + width * counts(1, r)
      first = first + counts(1, r)
    end do
  end subroutine domain_gather

  ! ---- the steps of a global search

  !> Keep local places first..last only.
  subroutine keep_range(p, first, last)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: first, last
    integer :: k

    if (first == 1 .and. last == p%n) return
    call reorder_particles(p, [(k, k = first, last)])
    p%n = max(last - first + 1, 0)
  end subroutine keep_range

  subroutine global_bounds(p, lower, upper)
    type(particles_t), intent(in) :: p
    real(dp), intent(out) :: lower(3), upper(3)
    integer :: d

    lower = 0.0_dp
    upper = 0.0_dp
    do d = 1, p%dim
      if (p%n > 0) then
        lower(d) = minval(p%x(d, 1:p%n))
        upper(d) = maxval(p%x(d, 1:p%n))
      else
        lower(d) = huge(1.0_dp)
        upper(d) = -huge(1.0_dp)
      end if
      lower(d) = comm_min(lower(d))
      upper(d) = comm_max(upper(d))
    end do
  end subroutine global_bounds

  !> The number of particles on the ranks below this one.
  integer(i8) function exclusive_offset(n) result(offset)
    integer, intent(in) :: n
    integer, allocatable :: counts(:, :)
    integer :: r

    call comm_allgather([n], counts)
    offset = 0
    do r = 1, comm_rank()
      offset = offset + counts(1, r)
    end do
  end function exclusive_offset

  !> Send each sorted owned particle to the rank whose range of the global order holds its key,
  !> then put what arrived in key order.
  subroutine migrate(p, keys, cuts, work)
    type(particles_t), intent(inout) :: p
    type(keys_t), intent(inout) :: keys
    type(keys_t), intent(in) :: cuts
    real(dp), allocatable, intent(inout) :: work(:)
    type(particles_t) :: arrived
    type(keys_t) :: got
    integer, allocatable :: send_counts(:), receive_counts(:), order(:)
    real(dp), allocatable :: send(:), received(:), xs(:), x_got(:)
    integer :: width, k, r, n_ranks, first

    n_ranks = comm_size()
    call rank_counts(keys, cuts, send_counts)
    receive_counts = comm_alltoall(send_counts)
    width = particle_width(p)
    ! the particles go in key order, so each rank's share is one block of the local order
    call pack_by_rank(p, [(k, k = 1, p%n)], send_counts, send)
    call comm_alltoallv(send, width * send_counts, received, width * receive_counts)
    call comm_alltoallv(keys%code, send_counts, got%code, receive_counts)
    call comm_alltoallv(keys%previous, send_counts, got%previous, receive_counts)
    xs = keys%x
    call comm_alltoallv(xs, send_counts, x_got, receive_counts)
    got%x = x_got
    xs = work
    call comm_alltoallv(xs, send_counts, x_got, receive_counts)
    call allocate_like(arrived, p, sum(receive_counts))
    first = 1
    k = 1
    do r = 1, n_ranks
      call unpack_particles(arrived, first, receive_counts(r), received(k:k + width * receive_counts(r) - 1))
      first = first + receive_counts(r)
      k = k + width * receive_counts(r)
    end do
    order = key_order(got)
    call reorder_particles(arrived, order)
    call reorder_keys(got, order)
    keys = got
    work = x_got(order)
    p = arrived
  end subroutine migrate

  !> Keep the ranges of the last cut while the busiest rank's work under them stays within the
  !> threshold of the mean; otherwise (and at the first search) cut again.
  subroutine choose_cuts(dom, keys, work)
    type(domain_t), intent(inout) :: dom
    type(keys_t), intent(in) :: keys
    real(dp), intent(in) :: work(:)
    real(dp), allocatable :: loads(:, :), load(:)
    integer, allocatable :: counts(:)
    integer :: r, first

    if (dom%has_cuts) then
      call rank_counts(keys, dom%cuts, counts)
      allocate (load(size(counts)))
      first = 1
      do r = 1, size(counts)
        load(r) = sum(work(first:first + counts(r) - 1))
        first = first + counts(r)
      end do
      call comm_allgather(load, loads)
      load = sum(loads, dim=2)
      if (maxval(load) <= (1.0_dp + dom%threshold) * sum(load) / size(load)) return
    end if
    dom%cuts = splitters(keys, work)
    dom%has_cuts = .true.
    dom%rebalances = dom%rebalances + 1
  end subroutine choose_cuts

  !> Keys that cut the global order into ranges of equal work: each rank offers
  !> samples_per_rank keys of its sorted particles, each standing for the work of the particles
  !> since the one before it.
  function splitters(keys, work) result(cuts)
    type(keys_t), intent(in) :: keys
    real(dp), intent(in) :: work(:)
    type(keys_t) :: cuts, all_samples
    integer(i8) :: code(samples_per_rank), previous(samples_per_rank)
    real(dp) :: x(samples_per_rank), weight(samples_per_rank)
    integer(i8), allocatable :: code_all(:, :), previous_all(:, :)
    real(dp), allocatable :: x_all(:, :), weight_all(:, :), weights(:)
    integer, allocatable :: order(:)
    integer :: j, k, last, n, n_ranks, r
    real(dp) :: total, running

    n = size(keys%code)
    n_ranks = comm_size()
    code = huge(1_i8)
    previous = huge(1_i8)
    x = huge(1.0_dp)
    weight = 0.0_dp
    last = 0
    do j = 1, min(samples_per_rank, n)
      k = int((int(n, i8) * j) / min(samples_per_rank, n))
      code(j) = keys%code(k)
      previous(j) = keys%previous(k)
      x(j) = keys%x(k)
      weight(j) = sum(work(last + 1:k))
      last = k
    end do
    call comm_allgather(code, code_all)
    call comm_allgather(previous, previous_all)
    call comm_allgather(x, x_all)
    call comm_allgather(weight, weight_all)
    all_samples%code = reshape(code_all, [size(code_all)])
    all_samples%previous = reshape(previous_all, [size(previous_all)])
    all_samples%x = reshape(x_all, [size(x_all)])
    weights = reshape(weight_all, [size(weight_all)])
    order = key_order(all_samples)
    total = sum(weights)
    allocate (cuts%code(n_ranks - 1), cuts%previous(n_ranks - 1), cuts%x(n_ranks - 1))
    ! cut r: the first sample by which r/n_ranks of the particles are reached
    running = 0.0_dp
    r = 1
    do j = 1, size(order)
      running = running + weights(order(j))
      do while (r <= n_ranks - 1)
        if (running < total * real(r, dp) / real(n_ranks, dp)) exit
        cuts%code(r) = all_samples%code(order(j))
        cuts%previous(r) = all_samples%previous(order(j))
        cuts%x(r) = all_samples%x(order(j))
        r = r + 1
      end do
    end do
    do while (r <= n_ranks - 1)   ! no particles at all
      cuts%code(r) = huge(1_i8)
      cuts%previous(r) = huge(1_i8)
      cuts%x(r) = huge(1.0_dp)
      r = r + 1
    end do
  end function splitters

  !> Particles (in key order) for each rank: rank r takes the keys after cut r and up to cut
  !> r + 1 (rank 0 from the start, the last rank to the end).
  subroutine rank_counts(keys, cuts, counts)
    type(keys_t), intent(in) :: keys, cuts
    integer, allocatable, intent(out) :: counts(:)
    integer :: k, r

    allocate (counts(comm_size()))
    counts = 0
    r = 1
    do k = 1, size(keys%code)
      do while (r <= size(cuts%code))
        if (.not. key_after(keys, k, cuts, r)) exit
        r = r + 1
      end do
      counts(r) = counts(r) + 1
    end do
  end subroutine rank_counts

  !> The aligned Morton cells (a cell of level L holds the 8^L keys from a multiple of 8^L) that
  !> cover the keys from the smallest to the largest of `morton`, greedily from the smallest,
  !> each as the bounding box (lower x y z, upper x y z) of the owned particles in it; cells
  !> without particles are left out. The owned particles are in Morton order, so each cell's
  !> particles follow each other.
  function morton_cover(morton, x, dim) result(cells)
    type(keys_t), intent(in) :: morton
    real(dp), intent(in) :: x(:, :)
    integer, intent(in) :: dim
    real(dp), allocatable :: cells(:, :)
    integer(i8) :: start, last, span
    integer :: level, n, first, k

    allocate (cells(6, 64))
    n = 0
    k = 1
    if (size(morton%code) > 0) then
      start = morton%code(1)
      last = morton%code(size(morton%code))
      do while (start <= last)
        level = 0
        do while (level < 20)
          span = shiftl(1_i8, 3 * (level + 1))
          if (mod(start, span) /= 0 .or. start + span - 1 > last) exit
          level = level + 1
        end do
        span = shiftl(1_i8, 3 * level)
        first = k
        do while (k <= size(morton%code))
          if (morton%code(k) > start + span - 1) exit
          k = k + 1
        end do
        if (k > first) then
          n = n + 1
          if (n > size(cells, 2)) cells = reshape(cells, [6, 2 * size(cells, 2)], pad=[0.0_dp])
          cells(:, n) = [huge(1.0_dp), huge(1.0_dp), huge(1.0_dp), -huge(1.0_dp), -huge(1.0_dp), -huge(1.0_dp)]
          cells(1:dim, n) = minval(x(1:dim, first:k - 1), dim=2)
          cells(4:3 + dim, n) = maxval(x(1:dim, first:k - 1), dim=2)
        end if
        if (start > huge(1_i8) - span) exit
        start = start + span
      end do
    end if
    cells = cells(:, 1:n)
  end function morton_cover

  !> `cells` with room for `columns` cells (the extra ones empty).
  pure function pad_cells(cells, columns) result(padded)
    real(dp), intent(in) :: cells(:, :)
    integer, intent(in) :: columns
    real(dp) :: padded(6, columns)

    padded(1:3, :) = huge(1.0_dp)
    padded(4:6, :) = -huge(1.0_dp)
    padded(:, 1:size(cells, 2)) = cells
  end function pad_cells

  !> The Morton key of box indices b (x, y, z; 21 bits each): their bits interleaved, z the
  !> most significant of each triple.
  pure integer(i8) function morton_key(b) result(key)
    integer(i8), intent(in) :: b(3)
    integer :: bit, d

    key = 0_i8
    do bit = 20, 0, -1
      do d = 3, 1, -1
        key = ior(shiftl(key, 1), iand(shiftr(b(d), bit), 1_i8))
      end do
    end do
  end function morton_key

  !> Whether key a(i) comes after key b(j).
  pure logical function key_after(a, i, b, j)
    type(keys_t), intent(in) :: a, b
    integer, intent(in) :: i, j

    if (a%code(i) /= b%code(j)) then
      key_after = a%code(i) > b%code(j)
    else if (a%x(i) /= b%x(j)) then
      key_after = a%x(i) > b%x(j)
    else
      key_after = a%previous(i) > b%previous(j)
    end if
  end function key_after

  !> keys(order(1)), keys(order(2)), ...: the keys permuted as their particles are.
  pure subroutine reorder_keys(keys, order)
    type(keys_t), intent(inout) :: keys
    integer, intent(in) :: order(:)

    keys%code = keys%code(order)
    keys%previous = keys%previous(order)
    keys%x = keys%x(order)
  end subroutine reorder_keys

  !> The places of `keys` in increasing key order (a merge sort: the keys arrive as sorted
  !> runs, one per rank).
  function key_order(keys) result(order)
    type(keys_t), intent(in) :: keys
    integer, allocatable :: order(:), spare(:)
    integer :: n, width, left, middle, right, i, j, k
    logical :: take_left

    n = size(keys%code)
    order = [(k, k = 1, n)]
    allocate (spare(n))
    width = 1
    do while (width < n)
      left = 1
      do while (left <= n)
        middle = min(left + width, n + 1)
        right = min(left + 2 * width, n + 1)
        i = left
        j = middle
        do k = left, right - 1
          take_left = i < middle
          if (take_left .and. j < right) take_left = .not. key_after(keys, order(i), keys, order(j))
          if (take_left) then
            spare(k) = order(i)
            i = i + 1
          else
            spare(k) = order(j)
            j = j + 1
          end if
        end do
        left = right
      end do
      order = spare
      width = 2 * width
    end do
  end function key_order

  !> The halo: this rank's owned particles that each other rank needs, sent to it with their
  !> serial places; the local set, owned and halo, is then put in serial order. A rank's
  !> particles lie in the aligned Morton cells that cover its range of keys (morton_cover),
  !> each cut to the bounding box of its particles; a particle within `radius` of one of them
  !> (coordinate by coordinate, widened by a few ulps for the rounding of the distance tests)
  !> goes to that rank, so no pair of an owned particle is left out.
  subroutine build_halo(dom, p, places, radius, morton)
    type(domain_t), intent(inout) :: dom
    type(particles_t), intent(inout) :: p
    integer(i8), intent(in) :: places(:)
    real(dp), intent(in) :: radius
    type(keys_t), intent(in) :: morton      !< the owned particles' Morton keys, ascending
    real(dp) :: bounds(6), reach
    real(dp), allocatable :: all_bounds(:, :), owned(:), send(:), received(:), send_places(:), got_places(:)
    real(dp), allocatable :: cells(:, :), all_cells(:, :)
    integer, allocatable :: list(:), order(:), new_place(:), cell_counts(:, :)
    integer :: k, r, c, d, n_ranks, me, n_owned, width, n_halo, dim, max_cells
    logical, allocatable :: wanted(:)
    type(particles_t) :: local
    type(keys_t) :: serial

    n_ranks = comm_size()
    me = comm_rank() + 1
    n_owned = p%n
    dim = p%dim
    bounds(1:3) = huge(1.0_dp)
    bounds(4:6) = -huge(1.0_dp)
    do d = 1, dim
      if (n_owned == 0) cycle
      bounds(d) = minval(p%x(d, 1:n_owned))
      bounds(3 + d) = maxval(p%x(d, 1:n_owned))
    end do
    call comm_allgather(bounds, all_bounds)
    reach = radius
    do d = 1, dim
      if (n_owned > 0) reach = max(reach, radius + 64.0_dp * epsilon(1.0_dp) * maxval(abs(p%x(d, 1:n_owned))))
    end do
    reach = comm_max(reach)
    ! every rank's covering cells, each clipped to its bounding box (6 numbers a cell)
    cells = morton_cover(morton, p%x, dim)
    call comm_allgather([size(cells, 2)], cell_counts)
    max_cells = maxval(cell_counts)
    call comm_allgather(reshape(pad_cells(cells, max_cells), [6 * max_cells]), all_cells)
    allocate (wanted(n_owned))
    if (allocated(dom%send_list)) deallocate (dom%send_list)
    allocate (dom%send_list(0))
    dom%send_counts = 0
    do r = 1, n_ranks
      if (r == me .or. all_bounds(1, r) > all_bounds(4, r)) cycle
      if (any(bounds(1:dim) > all_bounds(4:3 + dim, r) + reach) .or. &
          any(bounds(4:3 + dim) < all_bounds(1:dim, r) - reach)) cycle
      wanted = .false.
      do c = 1, cell_counts(1, r)
        associate (cell => all_cells(6 * (c - 1) + 1:6 * c, r))
          do k = 1, n_owned
            if (wanted(k)) cycle
            wanted(k) = all(p%x(1:dim, k) >= cell(1:dim) - reach) .and. all(p%x(1:dim, k) <= cell(4:3 + dim) + reach)
          end do
        end associate
      end do
      list = pack([(k, k = 1, n_owned)], wanted)
      dom%send_list = [dom%send_list, list]
      dom%send_counts(r) = size(list)
    end do
    dom%receive_counts = comm_alltoall(dom%send_counts)
    n_halo = sum(dom%receive_counts)
    width = particle_width(p)
    call pack_by_rank(p, dom%send_list, dom%send_counts, send)
    allocate (received(width * n_halo), got_places(n_halo))
    call comm_exchange(send, width * dom%send_counts, received, width * dom%receive_counts)
    send_places = real(places(dom%send_list), dp)   ! exact: places are below 2^53
    call comm_exchange(send_places, dom%send_counts, got_places, dom%receive_counts)
    ! owned first, then the halo rank by rank; then everything in serial order
    call allocate_like(local, p, n_owned + n_halo)
    call pack_particles(p, [(k, k = 1, n_owned)], owned)
    call unpack_particles(local, 1, n_owned, owned)
    call unpack_by_rank(local, [(k, k = n_owned + 1, n_owned + n_halo)], dom%receive_counts, received, width)
    serial%code = [places, nint(got_places, i8)]
    serial%previous = serial%code
    allocate (serial%x(n_owned + n_halo))
    serial%x = 0.0_dp
    order = key_order(serial)
    call reorder_particles(local, order)
    p = local
    allocate (new_place(n_owned + n_halo))
    new_place(order) = [(k, k = 1, n_owned + n_halo)]
    dom%place = serial%code(order)
    dom%owned = order <= n_owned
    dom%send_list = new_place(dom%send_list)
    dom%receive_list = new_place(n_owned + 1:n_owned + n_halo)
    dom%halo = n_halo
  end subroutine build_halo

  !> Unpack `buffer` (a packed block from each rank, counts(r) particles from rank r - 1) into
  !> the places `list`, rank by rank.
  subroutine unpack_by_rank(p, list, counts, buffer, width, selected)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: list(:), counts(:), width
    real(dp), intent(in) :: buffer(:)
    logical, intent(in), optional :: selected(:)
    integer :: r, first, at

    first = 1
    at = 1
    do r = 1, size(counts)
      if (counts(r) == 0) cycle
      call unpack_particles(p, 1, counts(r), buffer(at:at + width * counts(r) - 1), &
        list=list(first:first + counts(r) - 1), selected=selected)
      first = first + counts(r)
      at = at + width * counts(r)
    end do
  end subroutine unpack_by_rank

  !> Pack the particles of `list`, rank by rank (counts(r) of them for rank r - 1).
  subroutine pack_by_rank(p, list, counts, buffer, selected)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: list(:), counts(:)
    real(dp), allocatable, intent(out) :: buffer(:)
    logical, intent(in), optional :: selected(:)
    real(dp), allocatable :: part(:)
    integer :: r, first, at, width

    width = particle_width(p, selected)
    allocate (buffer(width * sum(counts)))
    first = 1
    at = 1
    do r = 1, size(counts)
      if (counts(r) == 0) cycle
      call pack_particles(p, list(first:first + counts(r) - 1), part, selected)
      buffer(at:at + size(part) - 1) = part
      first = first + counts(r)
      at = at + size(part)
    end do
  end subroutine pack_by_rank


end module domain
