!> A simulation: set up from a case file, advanced step by step, written as it goes.
!> Both the `sphsim` executable and the Python API drive this one object, so the two paths
!> give identical particle data. No module-level state: every simulation is self-contained.
module simulation
  use kinds, only: dp, i8
  use errors, only: error_t, fatal_error, status_run_failure, status_case_error
  use strings, only: to_text
  use case_type, only: case_t, density_summation, density_continuity, formulation_total_lagrangian, &
    correction_quadratic, correction_none
  use case_reader, only: read_case
  use particles, only: particles_t, id_order, type_virtual, true_density
  use particle_fields, only: field_info_t, field_visitor_t, particle_field_table, reorder_particles, &
    keep_particles, output_names, integer_output_names, readable_names, find_component, visit_field, field_selection, &
    field_present, group_strength, group_volumetric, group_walls
  use wall_particles, only: update_wall_state, apply_wall_friction, keep_out_of_walls
  use particle_setup, only: create_particles
  use pair_list, only: pair_list_t, empty_rows
  use neighbour_search, only: search_state_t, search_prepare, search_pairs, compare_with_direct, &
    check_global_search, search_position_code
  use comm, only: comm_active, comm_rank, comm_size, comm_min, comm_max, comm_sum, comm_any, comm_bcast_text, &
    comm_allgather
  use domain, only: domain_t, domain_start, domain_global_search, domain_refresh, domain_gather, domain_after_keep
  use density, only: summation_density, continuity_rate, shepard_density
  use material_models, only: update_material_state, stress_rates, return_mapping
  use forces, only: momentum_and_energy, xsph_velocity, velocity_gradient, compute_artificial_stress, &
    plain_pairs
  use viscosity, only: reconstructed_viscosity
  use total_lagrangian, only: reference_state_t, reference_init, reference_rates
  use mirror_walls, only: wall_pairs_t, build_wall_pairs, reflect_escapers
  use stress_tensor, only: von_mises_stress
  use leapfrog, only: start_leapfrog, predict, kick, drift
  use time_step, only: cfl_time_step, find_non_finite, find_runaway
  use kernel, only: kernel_w
  use h5part_writer, only: h5part_file_t, h5part_create, h5part_write_frame, h5part_write_run, &
    h5part_close, run_record_t, h5part_open_existing, h5part_resume_after
  use restart_state, only: restart_scalars_t, restart_write, restart_read
  !$ use omp_lib, only: omp_get_max_threads
  implicit none
  private
  public :: simulation_t, simulation_init, simulation_restart, simulation_advance, simulation_finish, simulation_field
  public :: simulation_synchronise, simulation_is_finished, field_names, simulation_particle_count

  !> Reads one component of a field (simulation_field).
  type, extends(field_visitor_t) :: component_reader_t
    integer :: component = 1
    integer, allocatable :: order(:)
    real(dp), allocatable :: values(:)
  contains
    procedure :: real1 => read_component_real1
    procedure :: real2 => read_component_real2
    procedure :: real3 => read_component_real3
    procedure :: int1 => read_component_int1
  end type component_reader_t

  integer, parameter :: phase_search = 1, phase_density = 2, phase_forces = 3, phase_update = 4, &
    phase_output = 5, phase_total = 6, phase_stress = 7

  type :: simulation_t
    type(case_t) :: case
    type(particles_t) :: p
    type(pair_list_t) :: pairs
    type(search_state_t) :: search
    type(wall_pairs_t) :: wall_pairs
    type(reference_state_t) :: reference   !< formulation = 'total_lagrangian'
    !> an MPI run on several ranks: this rank's share of the particles and its halo
    logical :: distributed = .false.
    type(domain_t) :: domain
    integer :: n_total = 0             !< particles on all ranks
    logical :: writes = .false.        !< frames are written (by rank 0 of an MPI run)
    real(dp), allocatable :: rank_load(:, :)   !< run_record_t: per-rank load at the last frame
    integer, allocatable :: order(:)   !< new particle order from the last global search
    type(h5part_file_t) :: output
    logical :: has_output = .false.
    real(dp) :: time = 0.0_dp
    real(dp) :: dt = 0.0_dp            !< last step taken
    real(dp) :: dt_previous = 0.0_dp   !< step before the current one (leapfrog predictor)
    real(dp) :: dt_floor = 0.0_dp      !< below this the time step has collapsed
    real(dp) :: next_output_time = 0.0_dp
    integer :: step = 0
    integer :: last_frame_step = -1
    logical :: synchronised = .false.  !< rates evaluated at the current time
    logical :: ready = .false.         !< particles exist: the run can step and write frames
    logical :: failed = .false.
    character(len=:), allocatable :: failure
    real(dp) :: phase_seconds(7) = 0.0_dp   !< wall-clock time of search, density, forces, update, output, total, stress
    integer :: removed_count = 0       !< material particles that left the domain
    integer :: wall_returns = 0        !< particles put back out of a wall (keep_out_of_walls)
    real(dp) :: removed_mass = 0.0_dp
    integer(i8) :: clock_start = 0
  end type simulation_t

contains

  !> Read and check the case, create the particles, open the results file and write frame 0.
  subroutine simulation_init(sim, case_path, out_path, error)
    type(simulation_t), intent(out) :: sim
    character(len=*), intent(in) :: case_path, out_path
    type(error_t), allocatable, intent(out) :: error

    sim%clock_start = clock()
    call read_case(case_path, sim%case, error)
    if (allocated(error)) return
    call create_particles(sim%case, sim%p, error)
    if (allocated(error)) return
    sim%n_total = sim%p%n
    sim%distributed = comm_active()
    if (sim%distributed) then
      call check_distributable(sim%case, sim%n_total, error)
      if (allocated(error)) return
      call domain_start(sim%domain, sim%p, sim%case%run%rebalance_threshold)
    end if
    call start_leapfrog(sim%p)
    sim%ready = .true.
    sim%failure = ''
    if (len_trim(out_path) > 0) then
      sim%writes = .true.
      if (comm_rank() == 0) call h5part_create(sim%output, trim(out_path), sim%case, error)
      call agree(error)
      if (allocated(error)) return
      sim%has_output = comm_rank() == 0
    end if
    call simulation_synchronise(sim, error)
    if (allocated(error)) then
      call record_failure(sim, error)
      return
    end if
    if (sim%case%run%dt > 0.0_dp) then
      sim%dt_floor = 1.0e-6_dp * sim%case%run%dt
      call check_fixed_step(sim, error)
      if (allocated(error)) return
    else
      sim%dt_floor = 1.0e-6_dp * comm_min(cfl_time_step(sim%p, sim%case%run%cfl))
    end if
    if (sim%case%run%dt_min > 0.0_dp) sim%dt_floor = sim%case%run%dt_min
    call write_frame(sim, error)
  end subroutine simulation_init

  !> Continue the run whose results file is `results_path` from its last complete frame: the
  !> case is read again (it fixes which fields exist), the state is restored from the file's
  !> restart record, frames after that one are dropped, and the run goes on writing into the
  !> same file. The steps taken are those of a run that never stopped, bit for bit.
  subroutine simulation_restart(sim, case_path, results_path, error)
    type(simulation_t), intent(out) :: sim
    character(len=*), intent(in) :: case_path, results_path
    type(error_t), allocatable, intent(out) :: error
    type(restart_scalars_t) :: scalars

    sim%clock_start = clock()
    call read_case(case_path, sim%case, error)
    if (allocated(error)) return
    if (comm_active()) then
      call fatal_error(error, status_case_error, case_path // ': a restart runs on one rank (the restart ' // &
        'record holds one rank''s search state); continue it without mpirun')
      return
    end if
    if (sim%case%sph%formulation == formulation_total_lagrangian .and. &
        (sim%case%sph%xsph_epsilon > 0.0_dp .or. size(sim%case%walls) > 0)) then
      call fatal_error(error, status_case_error, case_path // ': a total-Lagrangian run with XSPH or mirror ' // &
        'walls cannot be restarted (its reference pairs are not part of the restart record)')
      return
    end if
    call create_particles(sim%case, sim%p, error)
    if (allocated(error)) return
    call h5part_open_existing(sim%output, results_path, error)
    if (allocated(error)) return
    call restart_read(sim%output%file_id, results_path, scalars, sim%p, sim%search, sim%reference, error)
    if (allocated(error)) then
      call h5part_close(sim%output)   ! untouched: its run record still tells how it ended
      return
    end if
    sim%has_output = .true.
    sim%writes = .true.
    sim%n_total = sim%p%n
    sim%time = scalars%time
    sim%dt = scalars%dt
    sim%dt_previous = scalars%dt_previous
    sim%dt_floor = scalars%dt_floor
    sim%next_output_time = scalars%next_output_time
    sim%step = scalars%step
    sim%last_frame_step = scalars%step
    sim%removed_count = scalars%removed_count
    sim%removed_mass = scalars%removed_mass
    sim%wall_returns = scalars%wall_returns
    sim%phase_seconds = scalars%phase_seconds
    sim%clock_start = sim%clock_start - int(scalars%phase_seconds(phase_total) * real(clock_rate(), dp), i8)
    call h5part_resume_after(sim%output, scalars%frame, output_names(sim%p), integer_output_names(sim%p), error)
    if (allocated(error)) return
    ! The rates of the restored state are those of the frame; the next step reads them and, for
    ! XSPH and the walls, the pairs, which follow from the positions and the search's candidates.
    if (sim%case%sph%formulation /= formulation_total_lagrangian) call search_pairs(sim%search, &
      sim%case%sph%search, sim%p%x, sim%p%h, sim%pairs, w_needed=kernel_values_needed(sim))
    sim%synchronised = .true.
    sim%ready = .true.
    sim%failure = ''
    call write_run_record(sim, error)
  end subroutine simulation_restart

  !> A fixed time step above the stable limit min h / (c + |v|) (Courant number 1) is refused,
  !> unless the case asks to run unstable for a stability study.
  subroutine check_fixed_step(sim, error)
    type(simulation_t), intent(in) :: sim
    type(error_t), allocatable, intent(out) :: error
    real(dp) :: limit

    if (sim%case%run%allow_unstable) return
    limit = comm_min(cfl_time_step(sim%p, 1.0_dp))
    if (sim%case%run%dt > limit) then
      call fatal_error(error, status_case_error, sim%case%path // ': &run: dt = ' // to_text(sim%case%run%dt) // &
        ' exceeds the stable limit ' // to_text(limit) // ' s (min h/(c + |v|), or sqrt(h/|a|), at t = 0); ' // &
        'use a smaller dt, the CFL step (dt = 0, cfl < 1), or allow_unstable = .true. for a stability study')
    end if
  end subroutine check_fixed_step

  !> The pair list of the current positions; a global search may reorder the particles.
  subroutine find_neighbours(sim)
    type(simulation_t), intent(inout) :: sim
    logical :: reorder, due

    if (sim%distributed) then
      ! every rank searches when one must: the ranges of the global order are cut again
      call check_global_search(sim%search, sim%case%sph%search, sim%p%x, sim%p%h, due)
      if (comm_any(due)) call domain_global_search(sim%domain, sim%search, sim%case%sph%search, sim%p, &
        sim%dt_previous, particle_work(sim))
    else
      call search_prepare(sim%search, sim%case%sph%search, sim%p%x, sim%p%h, sim%p%v, sim%dt_previous, &
        sim%order, reorder)
      if (reorder) call reorder_particles(sim%p, sim%order)
    end if
    call search_pairs(sim%search, sim%case%sph%search, sim%p%x, sim%p%h, sim%pairs, &
      w_needed=kernel_values_needed(sim))
    ! the halo's rows would only be summed to be overwritten by the owners' values
    if (sim%distributed) call empty_rows(sim%pairs, sim%domain%owned)
  end subroutine find_neighbours

  !> Each particle's share of a step's work, for cutting an MPI run into ranges: its pairs in
  !> the last pair list and itself (1 each before there is a list, or after a removal).
  function particle_work(sim) result(work)
    type(simulation_t), intent(in) :: sim
    real(dp), allocatable :: work(:)
    integer :: i

    allocate (work(sim%p%n))
    work = 1.0_dp
    if (sim%pairs%n /= sim%p%n .or. .not. allocated(sim%pairs%start)) return
    do i = 1, sim%p%n
      work(i) = 1.0_dp + real(sim%pairs%start(i + 1) - sim%pairs%start(i), dp)
    end do
  end function particle_work

  !> Whether any sum of this run reads the pairs' kernel values W_ij (not only their gradients):
  !> summation density and the Shepard filter, wall particles' state, artificial stress,
  !> gradient corrections, XSPH, the total-Lagrangian form. A Taylor bar needs none of them, and
  !> the position code then skips W (a Taylor step 4 % cheaper: 58.0 against 60.5 ms at 28 135
  !> on one thread, best of 3 side by side; pair_list says what guards the rest).
  logical function kernel_values_needed(sim) result(needed)
    type(simulation_t), intent(in) :: sim

    associate (sph => sim%case%sph)
      needed = sph%density == density_summation .or. sph%density_filter_interval > 0 .or. sim%p%has_walls .or. &
        sim%p%artificial_stress .or. sph%gradient_correction /= correction_none .or. &
        sph%xsph_epsilon > 0.0_dp .or. sph%formulation == formulation_total_lagrangian
    end associate
  end function kernel_values_needed

  !> The rates of formulation = 'total_lagrangian': the first call searches the neighbours
  !> once and takes the positions as the reference; every call then evaluates F, the stress and
  !> the accelerations over the reference neighbours (total_lagrangian.f90).
  subroutine synchronise_total_lagrangian(sim, t0)
    type(simulation_t), intent(inout) :: sim
    integer(i8), intent(inout) :: t0
    integer :: i
    real(dp), allocatable :: lambda(:), mu(:)

    if (.not. sim%reference%ready) then
      call find_neighbours(sim)
      allocate (lambda(sim%p%n), mu(sim%p%n))
      do i = 1, sim%p%n
        associate (material => sim%case%materials(sim%p%material(i)))
          mu(i) = material%shear_modulus
          lambda(i) = material%bulk_modulus - 2.0_dp * material%shear_modulus / 3.0_dp
        end associate
      end do
      call reference_init(sim%reference, sim%p, sim%pairs, lambda, mu, quadratic=&
        sim%case%sph%gradient_correction == correction_quadratic)
      call add_time(sim, phase_search, t0)
    end if
    call reference_rates(sim%reference, sim%case%sph%alpha, sim%case%sph%beta, sim%case%sph%eta, &
      sim%case%run%gravity, sim%p)
    call add_time(sim, phase_stress, t0)
  end subroutine synchronise_total_lagrangian

  !> Evaluate all rates at the current time (idempotent until the next step moves particles).
  subroutine simulation_synchronise(sim, error)
    type(simulation_t), intent(inout) :: sim
    type(error_t), allocatable, intent(out) :: error
    integer(i8) :: t0
    logical :: continuity, fused
    character(len=:), allocatable :: report

    if (sim%synchronised) return
    continuity = sim%case%sph%density == density_continuity
    t0 = clock()
    call predict(sim%p, sim%dt_previous, continuity, kernel_w(sim%case%sph%kernel, sim%p%dim, 0.0_dp, 1.0_dp))
    if (sim%p%strength) call return_mapping(sim%case%materials, sim%p, kicked=.false.)
    call add_time(sim, phase_update, t0)
    if (sim%case%sph%formulation == formulation_total_lagrangian) then
      call synchronise_total_lagrangian(sim, t0)
    else
    call find_neighbours(sim)
    call build_wall_pairs(sim%case%walls, sim%p%x, sim%p%h, sim%p%v, sim%p%p, sim%p%stress, sim%case%sph%kernel, &
      sim%pairs, sim%wall_pairs)
    call add_time(sim, phase_search, t0)
    if (sim%case%sph%search_check) then
      report = compare_with_direct(sim%pairs, sim%p%x, sim%p%h, sim%case%sph%kernel, sim%p%id)
      if (len(report) > 0) then
        call fatal_error(error, status_run_failure, 'search check failed at step ' // to_text(sim%step) // &
          ': ' // report)
        return
      end if
    end if
    select case (sim%case%sph%density)
    case (density_summation)
      call summation_density(sim%pairs, sim%wall_pairs, sim%p%mass, sim%p%h, sim%case%sph%kernel, sim%p%dim, &
        sim%p%rho)
      ! the kicked stage's checks (return_mapping: the separation density) read rho_half, which
      ! summation does not integrate: the latest sum is the density there too (it stayed at the
      ! initial density, so a separated particle's kicked stress and history were never reset)
      sim%p%rho_half = sim%p%rho
    case (density_continuity)
      if (sim%case%sph%density_filter_interval > 0) then
        if (mod(sim%step, sim%case%sph%density_filter_interval) == 0 .and. sim%step > 0) then
          call shepard_density(sim%pairs, sim%wall_pairs, sim%case%sph%kernel, sim%p)
          call refresh_halo(sim, [character(len=24) :: 'rho', 'rho_half'])   ! read by continuity_rate
        end if
      end if
      ! solids get the rate from the velocity-gradient pass below
      if (.not. sim%p%strength) call continuity_rate(sim%pairs, sim%wall_pairs, sim%p)
    end select
    call refresh_halo(sim, [character(len=24) :: 'rho', 'rho_half', 'drho', 'hoop_factor'])
    call add_time(sim, phase_density, t0)
    call update_material_state(sim%case%materials, sim%p)
    call update_wall_state(sim%pairs, sim%case%run%gravity, sim%p)
    if (sim%p%has_walls) call refresh_halo(sim, [character(len=24) :: 'rho', 'rho_half', 'p', 'c', 'stress', &
      'stress_half', 'stress_rate', 'a', 'de', 'drho'])
    ! Solids on plain pairs (plain_pairs: Cartesian, no correction, no wall particles) sum the
    ! velocity gradient in the momentum sweep over the pairs, which reads the same pair data: the
    ! stress it uses is that of t_n either way (the rates change it only in the kick). The forces
    ! phase then holds the gradient's pair sums.
    ! the reconstructed viscosity reads this step's gradients in the momentum sweep: not fused
    fused = sim%p%strength .and. plain_pairs(sim%p) .and. .not. reconstructed_viscosity(sim%case%sph, sim%p)
    if (sim%p%strength) then
      if (sim%p%artificial_stress) call compute_artificial_stress(sim%p, sim%case%sph%artificial_stress)
      if (.not. fused) then
        call velocity_gradient(sim%pairs, sim%wall_pairs, sim%case%sph%gradient_correction, &
          continuity=continuity, pair_sums_done=.false., p=sim%p)
        call refresh_halo(sim, [character(len=24) :: 'grad_v', 'drho', 'grad_correction', 'correction_order', &
          'hoop_factor'])
      end if
    end if
    call add_time(sim, phase_stress, t0)
    call momentum_and_energy(sim%pairs, sim%wall_pairs, sim%case%sph, sim%case%sph%kernel, &
      sim%case%run%gravity, gradient_sums=fused, p=sim%p)
    call add_time(sim, phase_forces, t0)
    if (fused) call velocity_gradient(sim%pairs, sim%wall_pairs, sim%case%sph%gradient_correction, &
      continuity=continuity, pair_sums_done=.true., p=sim%p)
    if (sim%p%strength) call stress_rates(sim%case%materials, sim%p)
    call refresh_halo(sim, [character(len=24) :: 'a', 'de', 'drho', 'grad_v', 'grad_correction', &
      'correction_order', 'hoop_factor', 'stress_rate', 'volume_strain_rate', 'contact_force', 'contact_normal', &
      'contact_friction', 'contact_velocity'])
    call add_time(sim, phase_stress, t0)
    end if
    report = find_non_finite(sim%p)
    if (len(report) > 0) call fatal_error(error, status_run_failure, 'non-finite or invalid value at step ' // &
      to_text(sim%step) // ', time ' // to_text(sim%time) // ': ' // report)
    call agree(error)
    if (allocated(error)) return
    sim%synchronised = .true.
  end subroutine simulation_synchronise

  !> One leapfrog step: rates at t_n, time step, kick, drift; then a frame if one is due.
  subroutine take_step(sim, error)
    type(simulation_t), intent(inout) :: sim
    type(error_t), allocatable, intent(out) :: error
    real(dp) :: dt, remaining
    integer(i8) :: t0
    integer :: moved
    logical :: continuity
    character(len=:), allocatable :: report

    call simulation_synchronise(sim, error)
    if (allocated(error)) return
    if (sim%case%run%dt > 0.0_dp) then
      dt = sim%case%run%dt
    else
      dt = comm_min(cfl_time_step(sim%p, sim%case%run%cfl))
      if (dt >= huge(1.0_dp)) then
        call fatal_error(error, status_run_failure, 'the CFL time step is unbounded at step ' // &
          to_text(sim%step) // ': no particle has a sound speed, velocity or acceleration; set &run dt')
        return
      end if
    end if
    ! Land exactly on t_end rather than overshooting it.
    if (sim%case%run%t_end > 0.0_dp) then
      remaining = sim%case%run%t_end - sim%time
      if (remaining < dt * (1.0_dp + 1.0e-9_dp)) dt = remaining
    end if
    if (dt < sim%dt_floor) then
      call fatal_error(error, status_run_failure, 'time step collapsed at step ' // to_text(sim%step) // &
        ', time ' // to_text(sim%time) // ': dt = ' // to_text(dt) // ' is below dt_min = ' // &
        to_text(sim%dt_floor))
      return
    end if

    t0 = clock()
    continuity = sim%case%sph%density == density_continuity
    if (sim%case%run%damping > 0.0_dp .and. (sim%case%run%damping_time <= 0.0_dp .or. &
        sim%time < sim%case%run%damping_time)) call damp(sim%p, sim%case%run%damping)
    call apply_wall_friction(sim%p, 0.5_dp * (sim%dt_previous + dt))
    call kick(sim%p, sim%dt_previous, dt, continuity, kernel_w(sim%case%sph%kernel, sim%p%dim, 0.0_dp, 1.0_dp))
    if (sim%p%strength) call return_mapping(sim%case%materials, sim%p, kicked=.true.)
    if (sim%case%sph%xsph_epsilon > 0.0_dp) then
      call xsph_velocity(sim%pairs, sim%case%sph%xsph_epsilon, sim%p)
      call refresh_halo(sim, [character(len=24) :: 'x_dot'])
      call drift(sim%p, dt, use_x_dot=.true.)
    else
      call drift(sim%p, dt, use_x_dot=.false.)
    end if
    report = find_runaway(sim%p, dt, sim%case%sph%xsph_epsilon > 0.0_dp)
    if (len(report) > 0) call fatal_error(error, status_run_failure, 'non-finite or invalid value at step ' // &
      to_text(sim%step) // ', time ' // to_text(sim%time) // ': ' // report)
    call agree(error)
    if (allocated(error)) return
    if (size(sim%case%walls) > 0) call reflect_escapers(sim%case%walls, sim%p%x, sim%p%v, sim%p%v_half)
    if (sim%p%has_walls) then
      if (sim%distributed) then
        call keep_out_of_walls(sim%pairs, sim%p, moved, counted=sim%domain%owned)
        moved = comm_sum(moved)
        call refresh_halo(sim, [character(len=24) :: 'x', 'v', 'v_half'])
      else
        call keep_out_of_walls(sim%pairs, sim%p, moved)
      end if
      sim%wall_returns = sim%wall_returns + moved
    end if
    sim%dt = dt
    sim%dt_previous = dt
    sim%time = sim%time + dt
    sim%step = sim%step + 1
    sim%synchronised = .false.
    call remove_particles(sim)
    call add_time(sim, phase_update, t0)

    if (simulation_is_finished(sim) .or. output_due(sim)) then
      call simulation_synchronise(sim, error)
      if (allocated(error)) return
      call write_frame(sim, error)
    end if
  end subroutine take_step

  !> Dynamic relaxation: a -= c v for the material particles (walls follow their prescription).
  subroutine damp(p, c)
    type(particles_t), intent(inout) :: p
    real(dp), intent(in) :: c
    integer :: i

    do i = 1, p%n
      if (p%ptype(i) == type_virtual) cycle
      p%a(:, i) = p%a(:, i) - c * p%v(:, i)
    end do
  end subroutine damp

  !> Remove the wall particles of openings whose time has come, and material particles that
  !> have left the domain (counted: their number and mass are part of the results).
  subroutine remove_particles(sim)
    type(simulation_t), intent(inout) :: sim
    logical, allocatable :: keep(:)
    integer :: i, dim, n_removed
    real(dp) :: mass

    if (.not. (sim%case%run%has_domain .or. sim%p%has_walls)) return
    dim = sim%p%dim
    if (sim%p%has_walls) then
      ! pistons that reverse: from the step that reaches reverse_time on, the wall moves back
      do i = 1, sim%p%n
        if (sim%p%ptype(i) /= type_virtual) cycle
        if (sim%time >= sim%p%wall_reverse_time(i) * (1.0_dp - 1.0e-12_dp)) then
          sim%p%v(:, i) = -sim%p%v(:, i)
          sim%p%v_half(:, i) = -sim%p%v_half(:, i)
          sim%p%wall_reverse_time(i) = huge(1.0_dp)
        end if
        ! walls that start late: from the step that reaches start_time on, the wall moves
        if (sim%time >= sim%p%wall_start_time(i) * (1.0_dp - 1.0e-12_dp)) then
          sim%p%v(1:dim, i) = sim%p%wall_start_velocity(1:dim, i)
          sim%p%v_half(1:dim, i) = sim%p%wall_start_velocity(1:dim, i)
          sim%p%wall_start_time(i) = huge(1.0_dp)
        end if
        ! walls that stop: from the step that reaches stop_time on, the wall rests
        if (sim%time >= sim%p%wall_stop_time(i) * (1.0_dp - 1.0e-12_dp)) then
          sim%p%v(1:dim, i) = 0.0_dp
          sim%p%v_half(1:dim, i) = 0.0_dp
          sim%p%wall_stop_time(i) = huge(1.0_dp)
        end if
      end do
    end if
    allocate (keep(sim%p%n))
    keep = .true.
    n_removed = 0
    mass = 0.0_dp
    do i = 1, sim%p%n
      if (sim%p%ptype(i) == type_virtual) then
        keep(i) = sim%time < sim%p%wall_open_time(i) * (1.0_dp - 1.0e-12_dp)
      else if (sim%case%run%has_domain) then
        keep(i) = all(sim%p%x(1:dim, i) >= sim%case%run%domain_min(1:dim)) .and. &
          all(sim%p%x(1:dim, i) <= sim%case%run%domain_max(1:dim))
        if (.not. keep(i) .and. owned(sim, i)) then
          n_removed = n_removed + 1
          mass = mass + sim%p%mass(i)
        end if
      end if
    end do
    if (sim%distributed) then
      ! the halo copies leave with their owners; the totals are every rank's own particles
      n_removed = comm_sum(n_removed)
      mass = comm_sum(mass)
      sim%n_total = comm_sum(count_owned(sim, keep))
    else
      sim%n_total = count(keep)
    end if
    sim%removed_count = sim%removed_count + n_removed
    sim%removed_mass = sim%removed_mass + mass
    if (all(keep)) return
    if (sim%distributed) call domain_after_keep(sim%domain, keep)
    call keep_particles(sim%p, keep)
    sim%search%valid = .false.
  end subroutine remove_particles

  !> Whether local particle i is this rank's own (every particle of a run on one rank).
  logical function owned(sim, i)
    type(simulation_t), intent(in) :: sim
    integer, intent(in) :: i

    owned = .true.
    if (sim%distributed) owned = sim%domain%owned(i)
  end function owned

  integer function count_owned(sim, keep) result(n)
    type(simulation_t), intent(in) :: sim
    logical, intent(in) :: keep(:)

    n = count(keep .and. sim%domain%owned)
  end function count_owned

  !> The particles of the run (on every rank of an MPI run).
  integer function simulation_particle_count(sim) result(n)
    type(simulation_t), intent(in) :: sim
    n = sim%n_total
  end function simulation_particle_count

  !> Copy the fields a pair pass wrote, `names`, of the halo particles from their owners (MPI
  !> runs; domain). Each pass's list is the fields it assigns for every particle it visits.
  subroutine refresh_halo(sim, names)
    type(simulation_t), intent(inout) :: sim
    character(len=*), intent(in) :: names(:)
    if (sim%distributed) call domain_refresh(sim%domain, sim%p, field_selection(names))
  end subroutine refresh_halo

  !> Every rank of an MPI run ends up with the same error, or none: the error of the lowest
  !> rank that has one, with its status and message, so that all stop together.
  subroutine agree(error)
    type(error_t), allocatable, intent(inout) :: error
    integer :: source, status
    character(len=:), allocatable :: message

    if (.not. comm_active()) return
    source = comm_size()
    if (allocated(error)) source = comm_rank()
    source = comm_min(source)
    if (source == comm_size()) return
    status = 0
    message = ''
    if (comm_rank() == source) then
      status = error%status
      message = error%message
    end if
    status = comm_max(status)
    call comm_bcast_text(message, source)
    if (allocated(error)) deallocate (error)
    call fatal_error(error, status, message)
  end subroutine agree

  !> What an MPI run cannot split yet, refused before anything is written.
  subroutine check_distributable(c, n_total, error)
    type(case_t), intent(in) :: c
    integer, intent(in) :: n_total
    type(error_t), allocatable, intent(out) :: error
    character(len=:), allocatable :: reason

    reason = ''
    if (c%sph%formulation == formulation_total_lagrangian) then
      reason = 'formulation = ''total_lagrangian'' keeps its reference pairs on one rank'
    else if (c%sph%search%method /= search_position_code) then
      reason = 'the domain is cut along the position code: set &sph search = ''position_code'''
    else if (c%sph%search_check) then
      reason = 'search_check compares with a direct search on one rank'
    else if (n_total < comm_size()) then
      reason = 'it has ' // to_text(n_total) // ' particles for ' // to_text(comm_size()) // ' ranks'
    end if
    if (len(reason) > 0) call fatal_error(error, status_case_error, c%path // ': cannot run on ' // &
      to_text(comm_size()) // ' MPI ranks: ' // reason // '; run it on fewer ranks or without mpirun')
  end subroutine check_distributable

  logical function output_due(sim)
    type(simulation_t), intent(in) :: sim
    output_due = sim%case%run%output_interval > 0.0_dp .and. &
      sim%time >= sim%next_output_time - 1.0e-9_dp * sim%dt
  end function output_due

  logical function simulation_is_finished(sim) result(finished)
    type(simulation_t), intent(in) :: sim

    finished = .false.
    if (sim%case%run%n_steps > 0) finished = sim%step >= sim%case%run%n_steps
    if (sim%case%run%t_end > 0.0_dp) finished = finished .or. sim%time >= sim%case%run%t_end * (1.0_dp - 1.0e-12_dp)
  end function simulation_is_finished

  !> Advance `n_steps` steps, or (n_steps <= 0) until t_target; never past the case's end.
  subroutine simulation_advance(sim, n_steps, t_target, error)
    type(simulation_t), intent(inout) :: sim
    integer, intent(in) :: n_steps
    real(dp), intent(in) :: t_target
    type(error_t), allocatable, intent(out) :: error
    integer :: taken

    if (sim%failed) then
      call fatal_error(error, status_run_failure, 'the run has already failed: ' // sim%failure)
      return
    end if
    if (.not. sim%ready) then
      call fatal_error(error, status_case_error, 'the simulation was not set up')
      return
    end if
    taken = 0
    do
      if (simulation_is_finished(sim)) exit
      if (n_steps > 0) then
        if (taken >= n_steps) exit
      else
        if (sim%time >= t_target) exit
      end if
      call take_step(sim, error)
      if (allocated(error)) then
        call record_failure(sim, error)
        return
      end if
      taken = taken + 1
    end do
  end subroutine simulation_advance

  !> Write the final frame (if the run did not fail) and the run record, then close the file.
  subroutine simulation_finish(sim, error)
    type(simulation_t), intent(inout) :: sim
    type(error_t), allocatable, intent(out) :: error

    if (sim%ready .and. .not. sim%failed .and. sim%last_frame_step /= sim%step) then
      call simulation_synchronise(sim, error)
      if (allocated(error)) then
        call record_failure(sim, error)
      else
        call write_frame(sim, error)
      end if
    end if
    if (sim%has_output) then
      if (.not. allocated(error)) then
        call write_run_record(sim, error)
      else
        block
          type(error_t), allocatable :: ignored
          call write_run_record(sim, ignored)
        end block
      end if
      call h5part_close(sim%output)
      sim%has_output = .false.
    end if
  end subroutine simulation_finish

  subroutine record_failure(sim, error)
    type(simulation_t), intent(inout) :: sim
    type(error_t), intent(in) :: error

    if (error%status /= status_run_failure) return
    sim%failed = .true.
    sim%failure = error%message
  end subroutine record_failure

  subroutine write_frame(sim, error)
    type(simulation_t), intent(inout) :: sim
    type(error_t), allocatable, intent(out) :: error
    type(particles_t) :: full, own
    integer(i8) :: t0

    t0 = clock()
    sim%last_frame_step = sim%step
    if (sim%case%run%output_interval > 0.0_dp) then
      do while (sim%next_output_time <= sim%time + 1.0e-9_dp * max(sim%dt, tiny(1.0_dp)))
        sim%next_output_time = sim%next_output_time + sim%case%run%output_interval
      end do
    end if
    if (.not. sim%writes) return
    if (sim%distributed) then
      ! rank 0 writes the frame of every rank's particles (gathered in global order); no restart
      ! record: a restart runs on one rank
      call domain_gather(sim%domain, sim%p, full)
      call gather_rank_load(sim)
      if (sim%has_output) then
        own = sim%p
        sim%p = full
        call write_fields(sim, error)
        sim%p = own
      end if
      call agree(error)
    else
      call write_fields(sim, error)
      if (allocated(error)) return
      call write_restart_record(sim, error)
    end if
    if (allocated(error)) return
    call write_run_record(sim, error)
    call add_time(sim, phase_output, t0)
  end subroutine write_frame

  !> Each rank's owned and halo particles and communication time, for the run record.
  subroutine gather_rank_load(sim)
    type(simulation_t), intent(inout) :: sim
    real(dp), allocatable :: load(:, :), work(:)

    work = particle_work(sim)
    call comm_allgather([real(count(sim%domain%owned), dp), &
      real(sim%domain%halo, dp), sim%domain%exchange_seconds, sim%domain%migration_seconds, &
      real(sim%domain%rebalances, dp), sum(work, mask=sim%domain%owned)], load)
    sim%rank_load = transpose(load)
  end subroutine gather_rank_load

  !> The frame of the particle set sim%p, in id order.
  subroutine write_fields(sim, error)
    type(simulation_t), intent(inout) :: sim
    type(error_t), allocatable, intent(out) :: error
    character(len=16), allocatable :: real_names(:), int_names(:)
    real(dp), allocatable :: real_fields(:, :)
    integer, allocatable :: int_fields(:, :)
    integer :: k

    real_names = output_names(sim%p)
    int_names = integer_output_names(sim%p)
    allocate (real_fields(sim%p%n, size(real_names)), int_fields(sim%p%n, size(int_names)))
    do k = 1, size(real_names)
      call simulation_field(sim, trim(real_names(k)), real_fields(:, k), error)
      if (allocated(error)) return
    end do
    block
      real(dp), allocatable :: values(:)
      allocate (values(sim%p%n))
      do k = 1, size(int_names)
        call simulation_field(sim, trim(int_names(k)), values, error)
        if (allocated(error)) return
        int_fields(:, k) = nint(values)
      end do
    end block
    call h5part_write_frame(sim%output, sim%time, sim%step, real_names, real_fields, int_names, int_fields, error, &
      removed_mass=sim%removed_mass, removed_count=sim%removed_count)
  end subroutine write_fields

  !> The restart record of the frame just written (restart_state).
  subroutine write_restart_record(sim, error)
    type(simulation_t), intent(inout) :: sim
    type(error_t), allocatable, intent(out) :: error
    type(restart_scalars_t) :: scalars

    scalars%frame = sim%output%frames - 1
    scalars%step = sim%step
    scalars%removed_count = sim%removed_count
    scalars%wall_returns = sim%wall_returns
    scalars%time = sim%time
    scalars%dt = sim%dt
    scalars%dt_previous = sim%dt_previous
    scalars%dt_floor = sim%dt_floor
    scalars%next_output_time = sim%next_output_time
    scalars%removed_mass = sim%removed_mass
    scalars%phase_seconds = sim%phase_seconds
    scalars%phase_seconds(phase_total) = seconds_since(sim%clock_start)
    call restart_write(sim%output%file_id, scalars, sim%p, sim%search, sim%reference, error)
  end subroutine write_restart_record

  subroutine write_run_record(sim, error)
    type(simulation_t), intent(inout) :: sim
    type(error_t), allocatable, intent(out) :: error
    type(run_record_t) :: record

    if (.not. sim%has_output) return
    if (sim%failed) then
      record%status = 'failed: ' // sim%failure
    else if (simulation_is_finished(sim) .and. sim%last_frame_step == sim%step) then
      record%status = 'completed'
    else
      record%status = 'running'
    end if
    record%steps = sim%step
    record%time = sim%time
    record%threads = 1
    !$ record%threads = omp_get_max_threads()
    record%ranks = comm_size()
    if (allocated(sim%rank_load)) record%rank_load = sim%rank_load
    sim%phase_seconds(phase_total) = seconds_since(sim%clock_start)
    record%phase_seconds = sim%phase_seconds
    record%counters = [sim%search%global_searches, sim%search%insertion_sorts, sim%search%radix_sorts, &
      sim%wall_returns]
    call h5part_write_run(sim%output, record, error)
  end subroutine write_run_record

  !> Names of the real per-particle fields written to each frame of the simulation, in frame
  !> order (particle_fields: output_names).
  function field_names(sim) result(names)
    type(simulation_t), intent(in) :: sim
    character(len=16), allocatable :: names(:)

    names = output_names(sim%p)
  end function field_names

  !> One field of the synchronised state, in increasing particle-id order, as reals: any
  !> component name of the field list (frames' fields, id, type, material, ax ay az).
  subroutine simulation_field(sim, name, values, error)
    type(simulation_t), intent(inout) :: sim
    character(len=*), intent(in) :: name
    real(dp), intent(out) :: values(:)
    type(error_t), allocatable, intent(out) :: error
    integer :: field, component, i
    integer, allocatable :: order(:)
    type(component_reader_t) :: reader

    if (size(values) /= sim%p%n) then
      call fatal_error(error, status_case_error, 'field ' // name // ': buffer holds ' // &
        to_text(size(values)) // ' values for ' // to_text(sim%p%n) // ' particles')
      return
    end if
    call find_component(sim%p, name, field, component)
    if (field == 0) then
      call fatal_error(error, status_case_error, unknown_field_message(sim%p, name))
      return
    end if
    order = id_order(sim%p)
    select case (name)
    case ('rho')
      do i = 1, sim%p%n
        values(i) = true_density(sim%p, order(i))
      end do
    case ('wall_force')
      values = sim%p%contact_force(order) * sim%p%mass(order)
    case ('von_mises')
      do i = 1, sim%p%n
        values(i) = von_mises_stress(sim%p%stress(:, order(i)))
      end do
    case ('material')
      values = real(sim%case%materials(sim%p%material(order))%id, dp)
    case default
      reader%component = component
      reader%order = order
      call visit_field(sim%p, field, reader)
      values = reader%values
    end select
  end subroutine simulation_field

  !> Why a field name was refused: the names this simulation has, or the condition under which
  !> the name exists.
  function unknown_field_message(p, name) result(message)
    type(particles_t), intent(in) :: p
    character(len=*), intent(in) :: name
    character(len=:), allocatable :: message
    character(len=16), allocatable :: names(:)
    type(field_info_t), allocatable :: fields(:)
    integer :: k

    fields = particle_field_table()
    do k = 1, size(fields)
      if (index(' ' // trim(fields(k)%components) // ' ', ' ' // name // ' ') == 0) cycle
      if (field_present(p, fields(k))) then
        message = "field '" // name // "' does not exist in " // to_text(p%dim) // 'D'
        return
      end if
      select case (fields(k)%group)
      case (group_strength)
        message = "field '" // name // "' exists only with a solid material"
      case (group_volumetric)
        message = "field '" // name // "' exists only with drucker_prager or krieg materials"
      case (group_walls)
        message = "field '" // name // "' exists only with wall particles"
      case default
        message = "field '" // name // "' exists only with the option that allocates it"
      end select
      return
    end do
    names = readable_names(p)
    message = "unknown field '" // name // "'; fields:"
    do k = 1, size(names)
      message = message // ' ' // trim(names(k))
    end do
  end function unknown_field_message

  !> Reads one component of a stored field in the given particle order.
  subroutine read_component_real1(self, info, a)
    class(component_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:)
    self%values = a(self%order)
  end subroutine read_component_real1

  subroutine read_component_real2(self, info, a)
    class(component_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :)
    self%values = a(self%component, self%order)
  end subroutine read_component_real2

  !> Component c of a rank-3 field counts its leading extents in storage order.
  subroutine read_component_real3(self, info, a)
    class(component_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    self%values = a(mod(self%component - 1, size(a, 1)) + 1, (self%component - 1) / size(a, 1) + 1, self%order)
  end subroutine read_component_real3

  subroutine read_component_int1(self, info, a)
    class(component_reader_t), intent(inout) :: self
    type(field_info_t), intent(in) :: info
    integer, allocatable, intent(inout) :: a(:)
    self%values = real(a(self%order), dp)
  end subroutine read_component_int1

  integer(i8) function clock()
    call system_clock(clock)
  end function clock

  integer(i8) function clock_rate()
    integer(i8) :: now
    call system_clock(now, clock_rate)
  end function clock_rate

  real(dp) function seconds_since(start)
    integer(i8), intent(in) :: start
    integer(i8) :: now, rate
    call system_clock(now, rate)
    seconds_since = real(now - start, dp) / real(rate, dp)
  end function seconds_since

  !> Charge the time since t0 to a phase and restart t0.
  subroutine add_time(sim, phase, t0)
    type(simulation_t), intent(inout) :: sim
    integer, intent(in) :: phase
    integer(i8), intent(inout) :: t0
    integer(i8) :: now, rate

    call system_clock(now, rate)
    sim%phase_seconds(phase) = sim%phase_seconds(phase) + real(now - t0, dp) / real(rate, dp)
    t0 = now
  end subroutine add_time

end module simulation
