!> The neighbour search the case asks for, behind one interface; every method returns the same
!> pair set. A step calls `search_prepare` (which may run a global search and return a new
!> particle order for the caller to apply) and then `search_pairs`.
module neighbour_search
  use kinds, only: dp, i8
  use parallel_config, only: parallel_light, parallel_pairs
  use pair_list, only: pair_list_t
  use kernel, only: kernel_support
  use direct_search, only: find_pairs_direct, fill_kernel_values
  use cell_list, only: find_pairs_cell_list
  use position_code, only: code_grid_t, thread_buffer_t, local_scratch_t, compute_codes, sort_codes, build_candidates, &
    candidates_to_pairs, sort_insertion, sort_radix
  implicit none
  private
  public :: search_state_t, search_settings_t, search_prepare, search_pairs, compare_with_direct, sorted, box_side
  public :: search_direct, search_cell_list, search_position_code
  public :: check_global_search, fastest, interval_for_speed

  integer, parameter :: search_direct = 1, search_cell_list = 2, search_position_code = 3

  type :: search_settings_t
    ! (set by the &sph reader from the parameter table, or by the API from its arguments)
    integer :: method
    integer :: kernel
    real(dp) :: box_factor    !< position-code box side / h_max; 0: territory radius (thesis: 1.5 h)
    real(dp) :: skin_factor   !< expansion h_t of the territory / h_max
    integer :: sort           !< position_code sort_auto / sort_insertion / sort_radix
  end type search_settings_t

  type :: search_state_t
    logical :: valid = .false.           !< candidates exist for the current particle order
    type(code_grid_t) :: grid
    integer(i8), allocatable :: codes(:)
    real(dp), allocatable :: x_at_search(:, :), h_at_search(:)
    integer, allocatable :: candidate_start(:), candidates(:)
    type(local_scratch_t) :: scratch     !< of the local search (candidates_to_pairs)
    type(thread_buffer_t), allocatable :: buffers(:)   !< scratch of the global search
    real(dp) :: skin = 0.0_dp
    integer :: steps_since = 0
    integer :: steps_allowed = huge(1)   !< thesis Eq. 20 with the closing speed 2 v_max
    logical :: sorted_before = .false.
    ! Statistics, reported in the results file.
    integer :: global_searches = 0
    integer :: insertion_sorts = 0
    integer :: radix_sorts = 0
  end type search_state_t

contains

  !> Decide whether a global search is due and run its sort. On return, if `reorder` is true,
  !> the caller must reorder every particle array so that new place k holds old particle
  !> order(k), and pass the reordered positions to search_pairs.
  subroutine search_prepare(state, settings, x, h, v, dt, order, reorder)
    type(search_state_t), intent(inout) :: state
    type(search_settings_t), intent(in) :: settings
    real(dp), intent(in) :: x(:, :), h(:), v(:, :), dt
    integer, allocatable, intent(inout) :: order(:)
    logical, intent(out) :: reorder
    integer :: n, used
    real(dp) :: h_max
    logical :: due

    reorder = .false.
    if (settings%method /= search_position_code) return
    n = size(x, 2)
    call check_global_search(state, settings, x, h, due)
    if (.not. due) return

    ! Global search: codes, sort, new order.
    h_max = 0.0_dp
    if (n > 0) h_max = maxval(h)
    if (allocated(state%codes)) then
      if (size(state%codes) /= n) deallocate (state%codes)
    end if
    if (.not. allocated(state%codes)) allocate (state%codes(n))
    if (allocated(order)) then
      if (size(order) /= n) deallocate (order)
    end if
    if (.not. allocated(order)) allocate (order(n))
    call compute_codes(x, box_side(settings%box_factor, kernel_support(settings%kernel), settings%skin_factor, &
      h_max), state%grid, state%codes)
    call sort_codes(state%codes, order, settings%sort, state%sorted_before .and. state%valid, x, used)
    if (used == sort_insertion) state%insertion_sorts = state%insertion_sorts + 1
    if (used == sort_radix) state%radix_sorts = state%radix_sorts + 1
    state%sorted_before = .true.
    state%skin = settings%skin_factor * h_max
    state%steps_allowed = interval_estimate(state%skin, v, dt)
    state%global_searches = state%global_searches + 1
    state%valid = .false.          ! candidates are built by search_pairs on the new order
    reorder = .true.
  end subroutine search_prepare

  !> Count a step and say whether a global search is due: the candidates are gone (first step,
  !> removal), the skin may be closed (max_drift), or the thesis's interval has passed. An MPI
  !> run searches on every rank when any rank finds one due.
  subroutine check_global_search(state, settings, x, h, due)
    type(search_state_t), intent(inout) :: state
    type(search_settings_t), intent(in) :: settings
    real(dp), intent(in) :: x(:, :), h(:)
    logical, intent(out) :: due

    state%steps_since = state%steps_since + 1
    if (state%valid) then
      if (size(state%h_at_search) /= size(x, 2)) state%valid = .false.
    end if
    due = .true.
    if (state%valid) due = .not. (state%steps_since < state%steps_allowed .and. &
      2.0_dp * max_drift(state, x, h, kernel_support(settings%kernel)) < state%skin)
  end subroutine check_global_search

  !> The pair list of the current positions, with kernel values and gradients (unless
  !> `kernel_values` is false: benchmarks time the search alone). With `w_needed` false the
  !> position code stores the gradient factors alone (pair_list); the other methods store both.
  subroutine search_pairs(state, settings, x, h, pairs, kernel_values, w_needed)
    type(search_state_t), intent(inout) :: state
    type(search_settings_t), intent(in) :: settings
    real(dp), intent(in) :: x(:, :), h(:)
    type(pair_list_t), intent(inout) :: pairs
    logical, intent(in), optional :: kernel_values, w_needed
    real(dp) :: kappa
    integer :: with_kernel
    logical :: values

    kappa = kernel_support(settings%kernel)
    select case (settings%method)
    case (search_cell_list)
      call find_pairs_cell_list(x, h, kappa, pairs)
    case (search_position_code)
      if (.not. state%valid) then
        call build_candidates(x, h, state%codes, state%grid, kappa, state%skin, state%candidate_start, &
          state%candidates, state%buffers)
        state%x_at_search = x
        state%h_at_search = h
        state%steps_since = 0
        state%valid = .true.
      end if
      with_kernel = settings%kernel
      if (present(kernel_values)) then
        if (.not. kernel_values) with_kernel = 0
      end if
      values = .true.
      if (present(w_needed)) values = w_needed
      call candidates_to_pairs(x, h, kappa, state%candidate_start, state%candidates, pairs, with_kernel, &
        state%scratch, values)
      return                 ! kernel values are computed with the pairs
    case default
      call find_pairs_direct(x, h, settings%kernel, pairs, kernel_values)
      return
    end select
    if (present(kernel_values)) then
      if (.not. kernel_values) return
    end if
    call fill_kernel_values(x, h, settings%kernel, pairs)
  end subroutine search_pairs

  !> Side of the position code's boxes: box_factor h_max, or with box_factor = 0 the territory
  !> radius (kappa + skin) h_max. Each pair is found once, from the particle earlier in code
  !> order, in the rows of boxes after its own; with boxes as wide as the territory, that is 5
  !> rows of 3 boxes in 3D. Measured with api_time_search, a full search takes 8-16 %
  !> less than with the thesis's 1.5 h (a 1e6 lattice, a 73 000-particle Taylor bar, a 2D
  !> lattice of 4.9e5); the time steps of a Taylor bar take 2-3 % more. Boxes are no smaller than
  !> 1/30 of the territory radius, so that a territory spans at most 61 x 61 rows of boxes
  !> (each thread keeps a cursor for every row offset).
  pure real(dp) function box_side(box_factor, kappa, skin_factor, h_max) result(side)
    real(dp), intent(in) :: box_factor, kappa, skin_factor, h_max

    if (box_factor > 0.0_dp) then
      side = max(box_factor, (kappa + skin_factor) / 30.0_dp) * h_max
    else
      side = (kappa + skin_factor) * h_max
    end if
  end function box_side

  !> Largest |x - x_at_search| + kappa max(h - h_at_search, 0)/2: a pair can only be missed once
  !> two particles together have closed the skin.
  real(dp) function max_drift(state, x, h, kappa) result(drift)
    type(search_state_t), intent(in) :: state
    real(dp), intent(in) :: x(:, :), h(:), kappa
    integer :: i

    drift = 0.0_dp
    !$omp parallel do default(none) shared(state, x, h, kappa) private(i) reduction(max:drift) &
    !$omp schedule(static) if(size(x, 2) >= parallel_light)
    do i = 1, size(x, 2)
      drift = max(drift, sqrt(sum((x(:, i) - state%x_at_search(:, i))**2)) + &
        0.5_dp * kappa * max(h(i) - state%h_at_search(i), 0.0_dp))
    end do
    !$omp end parallel do
  end function max_drift

  !> Thesis Eq. 20, n_s = int(h_t / (v_m dt)), with the closing speed 2 v_m of two particles
  !> moving toward each other. The drift check above keeps the search exact whatever this says.
  integer function interval_estimate(skin, v, dt) result(steps)
    real(dp), intent(in) :: skin, v(:, :), dt

    steps = interval_for_speed(skin, fastest(v), dt)
  end function interval_estimate

  !> The largest speed |v_i|.
  real(dp) function fastest(v) result(v_max)
    real(dp), intent(in) :: v(:, :)
    integer :: i

    v_max = 0.0_dp
    do i = 1, size(v, 2)
      v_max = max(v_max, sqrt(sum(v(:, i)**2)))
    end do
  end function fastest

  !> Eq. 20 for the fastest speed v_max (the largest over every rank in an MPI run).
  integer function interval_for_speed(skin, v_max, dt) result(steps)
    real(dp), intent(in) :: skin, v_max, dt
    real(dp) :: estimate

    steps = huge(1)
    if (v_max > 0.0_dp .and. dt > 0.0_dp) then
      estimate = skin / (2.0_dp * v_max * dt)
      if (estimate < real(huge(1), dp)) steps = max(int(estimate), 1)
    end if
  end function interval_for_speed

  !> '' when `pairs` holds exactly the pair set of direct search, else the first difference
  !> (in particle ids). Used by the case option search_check.
  function compare_with_direct(pairs, x, h, kernel_id, ids) result(report)
    type(pair_list_t), intent(in) :: pairs
    real(dp), intent(in) :: x(:, :), h(:)
    integer, intent(in) :: kernel_id, ids(:)
    character(len=:), allocatable :: report
    type(pair_list_t) :: reference
    integer, allocatable :: found(:), expected(:)
    integer :: i
    character(len=160) :: buffer

    report = ''
    call find_pairs_direct(x, h, kernel_id, reference)
    do i = 1, size(x, 2)
      found = sorted(pairs%neighbour(pairs%start(i):pairs%start(i + 1) - 1))
      expected = sorted(reference%neighbour(reference%start(i):reference%start(i + 1) - 1))
      if (size(found) /= size(expected)) then
        write (buffer, '(a,i0,a,i0,a,i0,a)') 'particle ', ids(i), ' has ', size(found), &
          ' neighbours, direct search finds ', size(expected)
        report = trim(buffer)
        return
      end if
      if (any(found /= expected)) then
        write (buffer, '(a,i0,a)') 'particle ', ids(i), ' has other neighbours than direct search finds'
        report = trim(buffer)
        return
      end if
    end do
  end function compare_with_direct

  pure function sorted(values) result(out)
    integer, intent(in) :: values(:)
    integer :: out(size(values))
    integer :: i, j, key

    out = values
    do i = 2, size(out)
      key = out(i)
      j = i - 1
      do while (j >= 1)
        if (out(j) <= key) exit
        out(j + 1) = out(j)
        j = j - 1
      end do
      out(j + 1) = key
    end do
  end function sorted

end module neighbour_search
