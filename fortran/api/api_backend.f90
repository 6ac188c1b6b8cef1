!> The implementation behind the f2py API module pysph_api (which f2py scans and must stay
!> trivial): handles, status codes and messages instead of stops.
module api_backend
  use kinds, only: dp
  use errors, only: error_t, status_ok, status_case_error
  use simulation, only: simulation_t, simulation_init, simulation_advance, simulation_finish, &
    simulation_field, simulation_synchronise, simulation_is_finished, field_names, simulation_restart
  use simulation_handles, only: new_handle, get_simulation, free_handle, valid_handle
  use case_type, only: case_t
  use case_reader, only: read_case
  use parameters, only: describe_parameters
  use kernel, only: kernel_w_dwdr, pair_kernel_row, pair_gradient_row, kernel_support, kernel_cubic_spline, &
    kernel_quintic_spline, kernel_wendland_c2
  use neighbour_search, only: search_state_t, search_settings_t, search_prepare, search_pairs, &
    compare_with_direct, sorted, search_direct, search_cell_list, search_position_code, box_side
  use position_code, only: sort_auto, sort_insertion, sort_radix, candidates_to_pairs, code_grid_t, &
    compute_codes, sort_codes, build_candidates, thread_buffer_t, local_scratch_t
  use kinds, only: i8
  use pair_list, only: pair_list_t
  use stress_tensor, only: jaumann_rate
  use elastic_solid, only: elastic_pressure
  use material_models, only: material_settings_t, model_traits, model_count, material_traits, initial_history, &
    material_point_update, update_material_state, stress_rates, return_mapping, model_elastic, model_von_mises, &
    model_drucker_prager, model_krieg
  use particles, only: particles_t, type_fixed
  use particle_fields, only: allocate_particles
  use leapfrog, only: start_leapfrog, predict, kick
  use material_traits, only: material_traits_t
  use von_mises, only: von_mises_settings_t
  use krieg, only: krieg_settings_t
  use drucker_prager, only: drucker_prager_settings_t
  use viscosity, only: limited_midpoint_approach
  implicit none
  private
  public :: backend_create, backend_check_case, backend_advance, backend_finish, backend_info, backend_get_field
  public :: backend_describe, backend_kernel, backend_threads, backend_find_pairs, backend_check_pairs
  public :: backend_time_search, backend_time_resort, backend_field_names, backend_material_point, &
    backend_material_traits
  public :: backend_krieg_point, backend_drucker_prager_point, backend_pair_kernel_row, backend_time_phases
  public :: backend_pair_gradient_row, backend_midpoint_approach

  integer, parameter :: message_length = 2048

contains

  !> A new simulation of a case (restart: continuing the run that wrote out_path).
  subroutine backend_create(case_path, out_path, restart, handle, status, message)
    character(len=*), intent(in) :: case_path, out_path
    logical, intent(in) :: restart
    integer, intent(out) :: handle, status
    character(len=message_length), intent(out) :: message
    type(error_t), allocatable :: error
    type(simulation_t), pointer :: sim

    handle = new_handle()
    sim => get_simulation(handle)
    if (restart) then
      call simulation_restart(sim, case_path, out_path, error)
    else
      call simulation_init(sim, case_path, out_path, error)
    end if
    call report(error, status, message)
    if (status /= status_ok) then
      ! Close what was opened; the failure is recorded in the file where there is one.
      block
        type(error_t), allocatable :: ignored
        call simulation_finish(sim, ignored)
      end block
      call free_handle(handle)
      handle = 0
    end if
  end subroutine backend_create

  subroutine backend_check_case(case_path, status, message)
    character(len=*), intent(in) :: case_path
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message
    type(error_t), allocatable :: error
    type(case_t) :: case

    call read_case(case_path, case, error)
    call report(error, status, message)
  end subroutine backend_check_case

  subroutine backend_advance(handle, n_steps, t_target, status, message)
    integer, intent(in) :: handle, n_steps
    real(dp), intent(in) :: t_target
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message
    type(error_t), allocatable :: error

    if (.not. checked(handle, status, message)) return
    call simulation_advance(get_simulation(handle), n_steps, t_target, error)
    call report(error, status, message)
  end subroutine backend_advance

  subroutine backend_finish(handle, status, message)
    integer, intent(in) :: handle
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message
    type(error_t), allocatable :: error

    if (.not. checked(handle, status, message)) return
    call simulation_finish(get_simulation(handle), error)
    call report(error, status, message)
    call free_handle(handle)
  end subroutine backend_finish

  subroutine backend_info(handle, n_particles, n_dimension, step, time, dt, t_end, max_steps, finished)
    integer, intent(in) :: handle
    integer, intent(out) :: n_particles, n_dimension, step, max_steps, finished
    real(dp), intent(out) :: time, dt, t_end
    type(simulation_t), pointer :: sim

    n_particles = 0; n_dimension = 0; step = 0; max_steps = 0; finished = 0
    time = 0.0_dp; dt = 0.0_dp; t_end = 0.0_dp
    if (.not. valid_handle(handle)) return
    sim => get_simulation(handle)
    n_particles = sim%p%n
    n_dimension = sim%p%dim
    step = sim%step
    time = sim%time
    dt = sim%dt
    t_end = sim%case%run%t_end
    max_steps = sim%case%run%n_steps
    if (simulation_is_finished(sim)) finished = 1
  end subroutine backend_info

  !> A field of the state at the current time (rates are evaluated first if needed).
  subroutine backend_get_field(handle, name, n, values, status, message)
    integer, intent(in) :: handle, n
    character(len=*), intent(in) :: name
    real(dp), intent(out) :: values(n)
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message
    type(error_t), allocatable :: error
    type(simulation_t), pointer :: sim

    values = 0.0_dp
    if (.not. checked(handle, status, message)) return
    sim => get_simulation(handle)
    if (.not. sim%failed) call simulation_synchronise(sim, error)
    if (.not. allocated(error)) call simulation_field(sim, name, values, error)
    call report(error, status, message)
  end subroutine backend_get_field

  subroutine backend_describe(path, fmt, status, message)
    character(len=*), intent(in) :: path, fmt
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message
    integer :: unit, iostat

    message = ''
    open (newunit=unit, file=path, status='replace', action='write', iostat=iostat)
    if (iostat /= 0) then
      status = 4
      message = "cannot write '" // path // "'"
      return
    end if
    call describe_parameters(unit, fmt == 'markdown')
    close (unit)
    status = status_ok
  end subroutine backend_describe

  !> A kernel value, for tests of the kernels and of the double-precision mapping.
  subroutine backend_kernel(kernel_name, dim, r, h, w, dwdr, status)
    character(len=*), intent(in) :: kernel_name
    integer, intent(in) :: dim
    real(dp), intent(in) :: r, h
    real(dp), intent(out) :: w, dwdr
    integer, intent(out) :: status
    integer :: kernel_id

    w = 0.0_dp
    dwdr = 0.0_dp
    status = status_ok
    kernel_id = kernel_id_of(kernel_name)
    if (kernel_id == 0) then
      status = status_case_error
      return
    end if
    if (dim < 1 .or. dim > 3 .or. h <= 0.0_dp .or. r < 0.0_dp) then
      status = status_case_error
      return
    end if
    call kernel_w_dwdr(kernel_id, dim, r, h, w, dwdr)
  end subroutine backend_kernel

  !> See api_pair_kernel_row; status 2 for an unknown kernel or invalid arguments.
  subroutine backend_pair_kernel_row(kernel_name, dim, r, h, w, gradient_factor, status)
    character(len=*), intent(in) :: kernel_name
    integer, intent(in) :: dim
    real(dp), intent(in) :: r(:), h(:)
    real(dp), intent(out) :: w(:), gradient_factor(:)
    integer, intent(out) :: status

    w = 0.0_dp
    gradient_factor = 0.0_dp
    status = status_case_error
    if (kernel_id_of(kernel_name) == 0 .or. dim < 1 .or. dim > 3) return
    if (any(h <= 0.0_dp) .or. any(r < 0.0_dp)) return
    status = status_ok
    w = r**2
    gradient_factor = h
    call pair_kernel_row(kernel_id_of(kernel_name), dim, w, gradient_factor)
  end subroutine backend_pair_kernel_row

  !> See api_pair_gradient_row; status 2 for an unknown kernel or invalid arguments.
  subroutine backend_pair_gradient_row(kernel_name, dim, r, h, gradient_factor, status)
    character(len=*), intent(in) :: kernel_name
    integer, intent(in) :: dim
    real(dp), intent(in) :: r(:), h(:)
    real(dp), intent(out) :: gradient_factor(:)
    integer, intent(out) :: status

    gradient_factor = 0.0_dp
    status = status_case_error
    if (kernel_id_of(kernel_name) == 0 .or. dim < 1 .or. dim > 3) return
    if (any(h <= 0.0_dp) .or. any(r < 0.0_dp)) return
    status = status_ok
    gradient_factor = h
    call pair_gradient_row(kernel_id_of(kernel_name), dim, r**2, gradient_factor)
  end subroutine backend_pair_gradient_row

  !> See api_midpoint_approach; status 2 for dim outside 1-3.
  subroutine backend_midpoint_approach(dim, v_ij, x_ij, grad_i, grad_j, approach, status)
    integer, intent(in) :: dim
    real(dp), intent(in) :: v_ij(3), x_ij(3), grad_i(3, 3), grad_j(3, 3)
    real(dp), intent(out) :: approach
    integer, intent(out) :: status

    approach = 0.0_dp
    status = status_case_error
    if (dim < 1 .or. dim > 3) return
    status = status_ok
    approach = limited_midpoint_approach(v_ij(1:dim), x_ij(1:dim), grad_i, grad_j, dim)
  end subroutine backend_midpoint_approach

  !> Kernel id of a kernel's name, 0 for an unknown name.
  pure integer function kernel_id_of(kernel_name) result(kernel_id)
    character(len=*), intent(in) :: kernel_name

    kernel_id = code_of(kernel_name, [character(len=14) :: 'cubic_spline', 'quintic_spline', 'wendland_c2'], &
      [kernel_cubic_spline, kernel_quintic_spline, kernel_wendland_c2], 0)
  end function kernel_id_of

  !> codes(k) for the k-th of the names the API takes, `otherwise` for a name not among them.
  pure integer function code_of(name, names, codes, otherwise) result(code)
    character(len=*), intent(in) :: name, names(:)
    integer, intent(in) :: codes(:), otherwise
    integer :: k

    k = findloc(names, name, dim=1)
    code = otherwise
    if (k > 0) code = codes(k)
  end function code_of

  !> Position-code sort of a sort's name: 'insertion', 'radix', anything else auto.
  pure integer function sort_id_of(sort) result(sort_id)
    character(len=*), intent(in) :: sort

    sort_id = code_of(sort, [character(len=9) :: 'insertion', 'radix'], [sort_insertion, sort_radix], sort_auto)
  end function sort_id_of

  !> One neighbour search of fixed points, for tests and benchmarks. Rows come back in the
  !> caller's particle order with neighbours ascending, whatever order the method works in.
  !> status 5: capacity too small (n_entries says how much is needed).
  subroutine backend_find_pairs(method, kernel_name, box_factor, skin_factor, sort, x, h, start, &
      neighbour, n_entries, status)
    character(len=*), intent(in) :: method, kernel_name, sort
    real(dp), intent(in) :: box_factor, skin_factor
    real(dp), intent(in) :: x(:, :), h(:)
    integer, intent(out) :: start(:), neighbour(:)
    integer, intent(out) :: n_entries, status
    type(search_settings_t) :: settings
    type(search_state_t) :: state
    type(pair_list_t) :: pairs
    integer, allocatable :: order(:), place(:), row(:)
    real(dp), allocatable :: xs(:, :), hs(:), v(:, :)
    logical :: reorder
    integer :: n, i, k, original, next

    n = size(x, 2)
    start = 1
    n_entries = 0
    call settings_from_names(method, kernel_name, sort, box_factor, skin_factor, settings, status)
    if (status /= status_ok) return

    xs = x
    hs = h
    allocate (v(size(x, 1), n), order(n), place(n))
    v = 0.0_dp
    order = [(i, i = 1, n)]
    call search_prepare(state, settings, xs, hs, v, 0.0_dp, order, reorder)
    if (reorder) then
      xs = xs(:, order)
      hs = hs(order)
    end if
    call search_pairs(state, settings, xs, hs, pairs)
    n_entries = pairs%n_entries
    if (n_entries > size(neighbour)) then
      status = 5
      return
    end if
    ! place(original) = index in the search's order
    do k = 1, n
      place(order(k)) = k
    end do
    next = 1
    do original = 1, n
      start(original) = next
      k = place(original)
      row = order(pairs%neighbour(pairs%start(k):pairs%start(k + 1) - 1))
      row = sorted(row)
      neighbour(next:next + size(row) - 1) = row
      next = next + size(row)
    end do
    start(n + 1) = next
  end subroutine backend_find_pairs

  !> Search settings from the names the API takes; status 2 for an unknown method.
  subroutine settings_from_names(method, kernel_name, sort, box_factor, skin_factor, settings, status)
    character(len=*), intent(in) :: method, kernel_name, sort
    real(dp), intent(in) :: box_factor, skin_factor
    type(search_settings_t), intent(out) :: settings
    integer, intent(out) :: status

    status = status_ok
    settings%method = code_of(method, [character(len=13) :: 'direct', 'cell_list', 'position_code'], &
      [search_direct, search_cell_list, search_position_code], 0)
    if (settings%method == 0) status = status_case_error
    ! an unknown kernel searches with the cubic spline's support
    settings%kernel = kernel_id_of(kernel_name)
    if (settings%kernel == 0) settings%kernel = kernel_cubic_spline
    settings%sort = sort_id_of(sort)
    settings%box_factor = box_factor
    settings%skin_factor = skin_factor
  end subroutine settings_from_names

  !> Time one search method on fixed points: `full` is a complete search from scratch (for the
  !> position code: codes, sort, reordering, candidates and the local search), `local` the
  !> local search alone (the per-step cost between global searches; = full for the others).
  !> Best of `repeats`, wall seconds; n_pairs counts each pair once.
  subroutine backend_time_search(method, sort, box_factor, skin_factor, x, h, repeats, full, local, &
      n_pairs, n_candidates, status)
    character(len=*), intent(in) :: method, sort
    real(dp), intent(in) :: box_factor, skin_factor, x(:, :), h(:)
    integer, intent(in) :: repeats
    real(dp), intent(out) :: full, local
    integer(i8), intent(out) :: n_pairs, n_candidates
    integer, intent(out) :: status
    type(search_settings_t) :: settings
    type(search_state_t) :: state
    type(pair_list_t) :: pairs
    real(dp), allocatable :: xs(:, :), hs(:), v(:, :)
    integer, allocatable :: order(:)
    logical :: reorder
    integer :: r
    integer(i8) :: t0, t1, rate

    status = status_ok
    full = huge(1.0_dp)
    local = huge(1.0_dp)
    n_pairs = 0
    n_candidates = 0
    call settings_from_names(method, 'cubic_spline', sort, box_factor, skin_factor, settings, status)
    if (status /= status_ok) return
    allocate (v(size(x, 1), size(x, 2)))
    v = 0.0_dp
    ! The position code's repeats -1 and 0 are not timed: a run keeps the search's buffers
    ! from one global search to the next (two of them take turns as the candidate list), so
    ! what a step pays is a search with its memory already touched (at 1e6 particles the first
    ! search from fresh memory takes about 1.3-1.4 times as long).
    do r = merge(-1, 1, settings%method == search_position_code), max(repeats, 1)
      xs = x
      hs = h
      state%valid = .false.
      state%sorted_before = .false.
      call system_clock(t0, rate)
      call search_prepare(state, settings, xs, hs, v, 0.0_dp, order, reorder)
      if (reorder) then
        xs = xs(:, order)
        hs = hs(order)
      end if
      call search_pairs(state, settings, xs, hs, pairs, kernel_values=.false.)
      call system_clock(t1)
      if (r > 0) full = min(full, real(t1 - t0, dp) / real(rate, dp))
    end do
    n_pairs = pairs%n_entries / 2
    if (settings%method == search_position_code) then
      n_candidates = state%candidate_start(size(x, 2) + 1) - 1
      do r = 1, max(repeats, 1)
        call system_clock(t0, rate)
        call candidates_to_pairs(xs, hs, kernel_support(kernel_cubic_spline), state%candidate_start, &
          state%candidates, pairs, 0, state%scratch, .false.)
        call system_clock(t1)
        local = min(local, real(t1 - t0, dp) / real(rate, dp))
      end do
    else
      local = full
    end if
  end subroutine backend_time_search

  !> Where a position-code search from scratch spends its time (for bench/search.py): best of
  !> `repeats` wall seconds of each phase, phases = codes, sort (radix), reorder of x and h,
  !> candidate lists, local search (pairs without kernel values).
  subroutine backend_time_phases(box_factor, skin_factor, x, h, repeats, phases)
    real(dp), intent(in) :: box_factor, skin_factor, x(:, :), h(:)
    integer, intent(in) :: repeats
    real(dp), intent(out) :: phases(5)
    type(code_grid_t) :: grid
    type(pair_list_t) :: pairs
    type(thread_buffer_t), allocatable :: buffers(:)
    integer(i8), allocatable :: codes(:)
    integer, allocatable :: order(:), start(:), candidates(:)
    type(local_scratch_t) :: scratch
    real(dp), allocatable :: xs(:, :), hs(:)
    real(dp) :: kappa, h_max, seconds(5)
    integer :: r, used, phase
    integer(i8) :: t(0:5), rate

    phases = huge(1.0_dp)
    if (size(x, 2) == 0) then
      phases = 0.0_dp
      return
    end if
    kappa = kernel_support(kernel_cubic_spline)
    h_max = maxval(h)
    allocate (codes(size(x, 2)), order(size(x, 2)))
    do r = 1, max(repeats, 1)
      call system_clock(t(0), rate)
      call compute_codes(x, box_side(box_factor, kappa, skin_factor, h_max), grid, codes)
      call system_clock(t(1))
      call sort_codes(codes, order, sort_radix, previous_sorted=.false., x=x, used=used)
      call system_clock(t(2))
      xs = x(:, order)
      hs = h(order)
      call system_clock(t(3))
      call build_candidates(xs, hs, codes, grid, kappa, skin_factor * h_max, start, candidates, buffers)
      call system_clock(t(4))
      call candidates_to_pairs(xs, hs, kappa, start, candidates, pairs, 0, scratch, values=.false.)
      call system_clock(t(5))
      do phase = 1, 5
        seconds(phase) = real(t(phase) - t(phase - 1), dp) / real(rate, dp)
      end do
      phases = min(phases, seconds)
    end do
  end subroutine backend_time_phases

  !> Time the re-sort of a global search after motion: particles sorted by their codes at
  !> x_before, then moved to x_after (same particle order), codes recomputed and sorted again.
  !> used = 2 insertion, 3 radix (auto may fall back from insertion to radix).
  subroutine backend_time_resort(sort, box_factor, x_before, x_after, h_max, seconds, used, descents)
    character(len=*), intent(in) :: sort
    real(dp), intent(in) :: box_factor, x_before(:, :), x_after(:, :), h_max
    real(dp), intent(out) :: seconds
    integer, intent(out) :: used, descents
    type(code_grid_t) :: grid
    integer(i8), allocatable :: codes(:)
    integer, allocatable :: order(:)
    real(dp), allocatable :: moved(:, :)
    integer :: method, k
    integer(i8) :: t0, t1, rate

    allocate (codes(size(x_before, 2)), order(size(x_before, 2)))
    call compute_codes(x_before, box_factor * h_max, grid, codes)
    call sort_codes(codes, order, sort_radix, previous_sorted=.false., x=x_before, used=used)
    moved = x_after(:, order)
    call compute_codes(moved, box_factor * h_max, grid, codes)
    descents = 0
    do k = 2, size(codes)
      if (codes(k) < codes(k - 1)) descents = descents + 1
    end do
    method = sort_id_of(sort)
    call system_clock(t0, rate)
    call sort_codes(codes, order, method, previous_sorted=.true., x=moved, used=used)
    call system_clock(t1)
    seconds = real(t1 - t0, dp) / real(rate, dp)
  end subroutine backend_time_resort

  subroutine backend_check_pairs(x, h, start, neighbour, status, message)
    real(dp), intent(in) :: x(:, :), h(:)
    integer, intent(in) :: start(:), neighbour(:)
    integer, intent(out) :: status
    character(len=2048), intent(out) :: message
    type(pair_list_t) :: pairs
    character(len=:), allocatable :: report
    integer :: i

    pairs%n = size(x, 2)
    pairs%start = start
    pairs%neighbour = neighbour
    pairs%n_entries = size(neighbour)
    report = compare_with_direct(pairs, x, h, kernel_cubic_spline, [(i, i = 1, size(x, 2))])
    status = status_ok
    message = report
    if (len(report) > 0) status = 3
  end subroutine backend_check_pairs


  !> The real fields of a simulation's frames, blank-separated (x y vx vy rho ... ).
  subroutine backend_field_names(handle, names, status)
    integer, intent(in) :: handle
    character(len=2048), intent(out) :: names
    integer, intent(out) :: status
    character(len=16), allocatable :: list(:)
    type(simulation_t), pointer :: sim
    integer :: k

    names = ''
    status = status_case_error
    if (.not. valid_handle(handle)) return
    sim => get_simulation(handle)
    list = field_names(sim)
    do k = 1, size(list)
      names = trim(names) // ' ' // trim(list(k))
    end do
    names = adjustl(names)
    status = status_ok
  end subroutine backend_field_names

  !> Drive one material point along a path of velocity gradients L_k (dv_a/dx_b, one per step
  !> of dt), recording after each step the deviator (xx, yy, zz, xy, yz, zx), the pressure and,
  !> where asked for, the equivalent plastic strain, eps_v and the model's history variable;
  !> status 2 and nothing driven when the caller found its parameters not `valid`.
  !> Both ways call the solver's point update (material_models: material_point_update):
  !> - explicit (leapfrog absent or 0): s += dt * Jaumann rate, eps_v -= dt tr(L), then the update, so
  !>   that the state after k steps is the exact sum of k strain increments (the single-element
  !>   checks against closed forms);
  !> - leapfrog 1: the solver's own time integration (drive_leapfrog), bit for bit what a particle
  !>   of an SPH run fed the same velocity gradients gets.
  !> The elastic and von Mises pressure follows the density, rho_k = rho_{k-1} exp(-dt tr L_k)
  !> (the continuity equation's exact solution; a point has no SPH sum).
  subroutine drive_point(material, valid, dt, velocity_gradients, leapfrog, stress, pressure, status, &
      plastic_strain, volume_strain, history)
    type(material_settings_t), intent(in) :: material
    logical, intent(in) :: valid
    real(dp), intent(in) :: dt, velocity_gradients(:, :, :)
    integer, intent(in), optional :: leapfrog
    real(dp), intent(out) :: stress(:, :), pressure(:)
    integer, intent(out) :: status
    real(dp), intent(out), optional :: plastic_strain(:), volume_strain(:), history(:)
    type(material_traits_t) :: traits
    real(dp) :: s(6), eps_v, eps_history, strain, p, rho
    integer :: k
    logical :: solver_steps

    status = status_case_error
    if (.not. valid) return
    status = status_ok
    solver_steps = .false.
    if (present(leapfrog)) solver_steps = leapfrog /= 0
    if (solver_steps) then
      call drive_leapfrog(material, dt, velocity_gradients, stress, pressure, plastic_strain, volume_strain, &
        history)
      return
    end if
    traits = material_traits(material)
    s = 0.0_dp
    eps_v = 0.0_dp
    eps_history = 0.0_dp
    strain = 0.0_dp
    p = 0.0_dp
    rho = material%reference_density
    do k = 1, size(velocity_gradients, 3)
      s = s + dt * jaumann_rate(material%shear_modulus, s, velocity_gradients(:, :, k))
      eps_v = eps_v - dt * (velocity_gradients(1, 1, k) + velocity_gradients(2, 2, k) + velocity_gradients(3, 3, k))
      call material_point_update(material, eps_v, s, eps_history, strain, p)
      if (.not. traits%volumetric) then
        rho = rho * exp(-dt * (velocity_gradients(1, 1, k) + velocity_gradients(2, 2, k) + velocity_gradients(3, 3, k)))
        p = elastic_pressure(material%bulk_modulus, material%reference_density, rho)
      end if
      stress(:, k) = s
      pressure(k) = p
      if (present(plastic_strain)) plastic_strain(k) = strain
      if (present(volume_strain)) volume_strain(k) = eps_v
      if (present(history)) history(k) = eps_history
    end do
  end subroutine drive_point

  !> The point as a one-particle set of the solver without pair sums: the solver's own stages in
  !> its order (simulation: simulation_synchronise, take_step). Step k: L_k into grad_v,
  !> stress_rates (Jaumann rate, -tr L), kick, return_mapping of the kicked state, then the
  !> predicted state at t_k (predict, return_mapping: the pressure of the volumetric models) and
  !> update_material_state. Recorded: the predicted deviator, eps_v and pressure at t_k and the
  !> kicked plastic strain and history, as the solver's fields hold them at t_k. The predicted
  !> state is the leapfrog's, s_k = s_{k-1/2} + dt/2 rate_{k-1}: where the path turns, it moves
  !> off the explicit sum by dt/2 times the jump of the rate.
  subroutine drive_leapfrog(material, dt, velocity_gradients, stress, pressure, plastic_strain, volume_strain, &
      history)
    type(material_settings_t), intent(in) :: material
    real(dp), intent(in) :: dt, velocity_gradients(:, :, :)
    real(dp), intent(out) :: stress(:, :), pressure(:)
    real(dp), intent(out), optional :: plastic_strain(:), volume_strain(:), history(:)
    type(material_settings_t) :: materials(1)
    type(material_traits_t) :: traits
    type(particles_t) :: p
    real(dp) :: dt_previous
    integer :: k

    materials(1) = material
    traits = material_traits(material)
    call allocate_particles(p, 1, 3, strength=.true., artificial_stress=.false., n_history=traits%n_history, &
      volumetric=traits%volumetric)
    ! held: the leapfrog leaves its (zero) velocity alone; its stress still evolves
    p%ptype(1) = type_fixed
    p%material(1) = 1
    p%rho(1) = material%reference_density
    if (traits%volumetric) p%history(1, 1) = initial_history(material, p%volume_strain(1))
    call start_leapfrog(p)
    dt_previous = 0.0_dp
    call predict(p, dt_previous, .false., 0.0_dp)
    call return_mapping(materials, p, kicked=.false.)
    ! the volumetric models' pressure is their return mapping's (they have no reference density
    ! here for the sound speed)
    if (.not. traits%volumetric) call update_material_state(materials, p)
    do k = 1, size(velocity_gradients, 3)
      p%grad_v(:, :, 1) = velocity_gradients(:, :, k)
      call stress_rates(materials, p)
      call kick(p, dt_previous, dt, .false., 0.0_dp)
      call return_mapping(materials, p, kicked=.true.)
      dt_previous = dt
      p%rho(1) = p%rho(1) * exp(-dt * (velocity_gradients(1, 1, k) + velocity_gradients(2, 2, k) + &
        velocity_gradients(3, 3, k)))
      call predict(p, dt_previous, .false., 0.0_dp)
      call return_mapping(materials, p, kicked=.false.)
      if (.not. traits%volumetric) call update_material_state(materials, p)
      stress(:, k) = p%stress(:, 1)
      pressure(k) = p%p(1)
      if (present(plastic_strain)) plastic_strain(k) = p%plastic_strain(1)
      if (present(volume_strain)) volume_strain(k) = p%volume_strain(1)
      if (present(history)) history(k) = p%history(1, 1)
    end do
  end subroutine drive_leapfrog

  !> model 'elastic' or 'von_mises': the pressure from the density (drive_point).
  subroutine backend_material_point(model, bulk_modulus, shear_modulus, yield_stress, reference_density, dt, &
      velocity_gradients, stress, pressure, plastic_strain, status, leapfrog)
    character(len=*), intent(in) :: model
    real(dp), intent(in) :: bulk_modulus, shear_modulus, yield_stress, reference_density, dt
    real(dp), intent(in) :: velocity_gradients(:, :, :)
    real(dp), intent(out) :: stress(:, :), pressure(:), plastic_strain(:)
    integer, intent(out) :: status
    integer, intent(in), optional :: leapfrog
    integer :: code

    code = code_of(model, [character(len=9) :: 'elastic', 'von_mises'], [model_elastic, model_von_mises], 0)
    call drive_point(material_settings_t(model=code, bulk_modulus=bulk_modulus, shear_modulus=shear_modulus, &
      reference_density=reference_density, von_mises=von_mises_settings_t(yield_stress=yield_stress)), &
      code /= 0, dt, velocity_gradients, leapfrog, stress, pressure, status, plastic_strain=plastic_strain)
  end subroutine backend_material_point

  !> A Krieg material point: eps_v integrated from -tr(L), pressure from the loading curve,
  !> return to the J2 = a0 + a1 p + a2 p^2 surface.
  subroutine backend_krieg_point(shear_modulus, bulk_modulus, a0, a1, a2, pressure_cutoff, curve_strain, &
      curve_pressure, dt, velocity_gradients, stress, pressure, volumetric_strain, status, leapfrog)
    real(dp), intent(in) :: shear_modulus, bulk_modulus, a0, a1, a2, pressure_cutoff, dt
    real(dp), intent(in) :: curve_strain(:), curve_pressure(:), velocity_gradients(:, :, :)
    real(dp), intent(out) :: stress(:, :), pressure(:), volumetric_strain(:)
    integer, intent(out) :: status
    integer, intent(in), optional :: leapfrog

    call drive_point(material_settings_t(model=model_krieg, bulk_modulus=bulk_modulus, shear_modulus=shear_modulus, &
      krieg=krieg_settings_t(yield_a0=a0, yield_a1=a1, yield_a2=a2, pressure_cutoff=pressure_cutoff, &
      loading_strain=curve_strain, loading_pressure=curve_pressure)), &
      size(curve_strain) >= 2, dt, velocity_gradients, leapfrog, stress, pressure, status, volume_strain=volumetric_strain)
  end subroutine backend_krieg_point

  !> A Drucker-Prager material point: p = K (eps_v - eps_v^p), then the return to the cone.
  !> Tension positive stress = s - p I.
  subroutine backend_drucker_prager_point(shear_modulus, bulk_modulus, alpha, k, alpha_psi, dt, &
      velocity_gradients, tension_cracking, stress, pressure, plastic_strain, plastic_volume, status, leapfrog)
    real(dp), intent(in) :: shear_modulus, bulk_modulus, alpha, k, alpha_psi, dt
    real(dp), intent(in) :: velocity_gradients(:, :, :)
    logical, intent(in) :: tension_cracking
    real(dp), intent(out) :: stress(:, :), pressure(:), plastic_strain(:), plastic_volume(:)
    integer, intent(out) :: status
    integer, intent(in), optional :: leapfrog

    call drive_point(material_settings_t(model=model_drucker_prager, bulk_modulus=bulk_modulus, &
      shear_modulus=shear_modulus, drucker_prager=drucker_prager_settings_t(alpha=alpha, k=k, alpha_psi=alpha_psi, &
      tension_cracking=tension_cracking)), &
      .not. (shear_modulus <= 0.0_dp .or. bulk_modulus <= 0.0_dp .or. alpha < 0.0_dp .or. k < 0.0_dp), &
      dt, velocity_gradients, leapfrog, stress, pressure, status, plastic_strain=plastic_strain, history=plastic_volume)
  end subroutine backend_drucker_prager_point

  !> The traits of material model number `index` (1 to model_count; 0 = how many there are),
  !> so that Python asks the compiled code what a model is.
  subroutine backend_material_traits(index, name, count, strength, volumetric, granular, loading_curve, &
      n_history, plastic)
    integer, intent(in) :: index
    character(len=16), intent(out) :: name
    integer, intent(out) :: count, n_history
    logical, intent(out) :: strength, volumetric, granular, loading_curve, plastic
    type(material_traits_t) :: traits

    count = model_count
    traits = model_traits(index)
    name = traits%name
    strength = traits%strength
    volumetric = traits%volumetric
    granular = traits%granular
    loading_curve = traits%loading_curve
    n_history = traits%n_history
    plastic = traits%plastic
  end subroutine backend_material_traits

  subroutine backend_threads(threads)
    !$ use omp_lib, only: omp_get_max_threads
    integer, intent(out) :: threads
    threads = 1
    !$ threads = omp_get_max_threads()
  end subroutine backend_threads

  logical function checked(handle, status, message)
    integer, intent(in) :: handle
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message

    checked = valid_handle(handle)
    status = status_ok
    message = ''
    if (.not. checked) then
      status = status_case_error
      message = 'invalid simulation handle (already finished or never created)'
    end if
  end function checked

  subroutine report(error, status, message)
    type(error_t), allocatable, intent(in) :: error
    integer, intent(out) :: status
    character(len=message_length), intent(out) :: message

    status = status_ok
    message = ''
    if (allocated(error)) then
      status = error%status
      message = error%message
    end if
  end subroutine report

end module api_backend
