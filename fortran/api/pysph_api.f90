!> The f2py-facing API: flat arrays, scalars and strings only. Every routine returns a status
!> (0 ok, 2 case error, 3 run failure, 4 I/O error) and a message instead of stopping.
!> This file is what f2py reads, so it only forwards to api_backend (f2py cannot parse derived
!> types, pointers or allocatable characters).
module pysph_api
  use kinds, only: dp, i8
  use api_backend, only: backend_create, backend_check_case, backend_advance, backend_finish, &
    backend_info, backend_get_field, backend_describe, backend_kernel, backend_threads, backend_find_pairs, &
    backend_check_pairs, backend_time_search, backend_time_resort, backend_field_names, backend_material_point, &
    backend_material_traits, &
    backend_krieg_point, backend_drucker_prager_point, backend_pair_kernel_row, backend_time_phases, &
    backend_pair_gradient_row, backend_midpoint_approach
  implicit none
  private
  public :: api_create, api_restart, api_check_case, api_advance, api_finish, api_info, api_get_field
  public :: api_describe, api_kernel, api_kernel_values, api_threads, api_find_pairs, api_check_pairs
  public :: api_time_search, api_time_resort, api_field_names, api_material_traits, api_material_point, api_krieg_point
  public :: api_drucker_prager_point, api_pair_kernel_row, api_time_phases, api_pair_gradient_row
  public :: api_midpoint_approach

contains

  !> Read a case, create its particles, open the results file (out_path '' = none), write frame 0.
  subroutine api_create(case_path, out_path, handle, status, message)
    character(len=*), intent(in) :: case_path, out_path
    integer, intent(out) :: handle, status
    character(len=2048), intent(out) :: message
    call backend_create(case_path, out_path, restart=.false., handle=handle, status=status, message=message)
  end subroutine api_create

  !> Continue the run of a case that wrote results_path, from its last complete frame, writing
  !> on into the same file (sphsim --restart).
  subroutine api_restart(case_path, results_path, handle, status, message)
    character(len=*), intent(in) :: case_path, results_path
    integer, intent(out) :: handle, status
    character(len=2048), intent(out) :: message
    call backend_create(case_path, results_path, restart=.true., handle=handle, status=status, message=message)
  end subroutine api_restart

  !> Read and validate a case file without running it.
  subroutine api_check_case(case_path, status, message)
    character(len=*), intent(in) :: case_path
    integer, intent(out) :: status
    character(len=2048), intent(out) :: message
    call backend_check_case(case_path, status, message)
  end subroutine api_check_case

  !> Advance n_steps steps (n_steps > 0) or until time t_target, never past the case's end.
  subroutine api_advance(handle, n_steps, t_target, status, message)
    integer, intent(in) :: handle, n_steps
    real(dp), intent(in) :: t_target
    integer, intent(out) :: status
    character(len=2048), intent(out) :: message
    call backend_advance(handle, n_steps, t_target, status, message)
  end subroutine api_advance

  !> Write the final frame and run record, close the file, free the handle.
  subroutine api_finish(handle, status, message)
    integer, intent(in) :: handle
    integer, intent(out) :: status
    character(len=2048), intent(out) :: message
    call backend_finish(handle, status, message)
  end subroutine api_finish

  subroutine api_info(handle, n_particles, n_dimension, step, time, dt, t_end, max_steps, finished)
    integer, intent(in) :: handle
    integer, intent(out) :: n_particles, n_dimension, step, max_steps, finished
    real(dp), intent(out) :: time, dt, t_end
    call backend_info(handle, n_particles, n_dimension, step, time, dt, t_end, max_steps, finished)
  end subroutine api_info

  subroutine api_get_field(handle, name, n, values, status, message)
    integer, intent(in) :: handle, n
    character(len=*), intent(in) :: name
    real(dp), intent(out) :: values(n)
    integer, intent(out) :: status
    character(len=2048), intent(out) :: message
    call backend_get_field(handle, name, n, values, status, message)
  end subroutine api_get_field

  !> Write the case-parameter table to a file, as 'text' or 'markdown'.
  subroutine api_describe(path, fmt, status, message)
    character(len=*), intent(in) :: path, fmt
    integer, intent(out) :: status
    character(len=2048), intent(out) :: message
    call backend_describe(path, fmt, status, message)
  end subroutine api_describe

  !> Kernel value and dW/dr; status 2 for an unknown kernel or invalid arguments.
  subroutine api_kernel(kernel_name, dim, r, h, w, dwdr, status)
    character(len=*), intent(in) :: kernel_name
    integer, intent(in) :: dim
    real(dp), intent(in) :: r, h
    real(dp), intent(out) :: w, dwdr
    integer, intent(out) :: status
    call backend_kernel(kernel_name, dim, r, h, w, dwdr, status)
  end subroutine api_kernel

  !> Kernel values and dW/dr at n distances (vectorised api_kernel).
  subroutine api_kernel_values(kernel_name, dim, n, r, h, w, dwdr, status)
    character(len=*), intent(in) :: kernel_name
    integer, intent(in) :: dim, n
    real(dp), intent(in) :: r(n), h
    real(dp), intent(out) :: w(n), dwdr(n)
    integer, intent(out) :: status
    integer :: k

    w = 0.0_dp
    dwdr = 0.0_dp
    do k = 1, n
      call backend_kernel(kernel_name, dim, r(k), h, w(k), dwdr(k), status)
      if (status /= 0) return
    end do
  end subroutine api_kernel_values

  !> Kernel values and (dW/dr)/r of n pairs at distances r with smoothing lengths h, by the
  !> row routine the searches use for every step's pair list (kernel:pair_kernel_row).
  subroutine api_pair_kernel_row(kernel_name, dim, n, r, h, w, gradient_factor, status)
    character(len=*), intent(in) :: kernel_name
    integer, intent(in) :: dim, n
    real(dp), intent(in) :: r(n), h(n)
    real(dp), intent(out) :: w(n), gradient_factor(n)
    integer, intent(out) :: status
    call backend_pair_kernel_row(kernel_name, dim, r, h, w, gradient_factor, status)
  end subroutine api_pair_kernel_row

  !> (dW/dr)/r alone of n pairs, by the row routine of pair lists that store no W
  !> (kernel:pair_gradient_row); the same numbers as api_pair_kernel_row's gradient_factor.
  subroutine api_pair_gradient_row(kernel_name, dim, n, r, h, gradient_factor, status)
    character(len=*), intent(in) :: kernel_name
    integer, intent(in) :: dim, n
    real(dp), intent(in) :: r(n), h(n)
    real(dp), intent(out) :: gradient_factor(n)
    integer, intent(out) :: status
    call backend_pair_gradient_row(kernel_name, dim, r, h, gradient_factor, status)
  end subroutine api_pair_gradient_row

  !> The artificial viscosity's pair approach with viscosity_reconstruction: (v_i* - v_j*) . x_ij
  !> after the slope-limited reconstruction of both velocities to the pair midpoint (forces:
  !> limited_midpoint_approach); the first dim entries are used, grad(a, b) = dv_a/dx_b.
  subroutine api_midpoint_approach(dim, v_ij, x_ij, grad_i, grad_j, approach, status)
    integer, intent(in) :: dim
    real(dp), intent(in) :: v_ij(3), x_ij(3), grad_i(3, 3), grad_j(3, 3)
    real(dp), intent(out) :: approach
    integer, intent(out) :: status
    call backend_midpoint_approach(dim, v_ij, x_ij, grad_i, grad_j, approach, status)
  end subroutine api_midpoint_approach

  !> Pairs of the first n of the points x(:, 1:n) by one search method ('direct', 'cell_list',
  !> 'position_code'): neighbours of point i are neighbour(start(i):start(i+1)-1), ascending;
  !> status 5 when capacity is too small (n_entries then gives the size needed). x holds at
  !> least one point (f2py cannot pass empty arrays), so n = 0 is possible.
  subroutine api_find_pairs(method, kernel_name, box_factor, skin_factor, sort, dim, n_points, n, x, h, &
      capacity, start, neighbour, n_entries, status)
    character(len=*), intent(in) :: method, kernel_name, sort
    real(dp), intent(in) :: box_factor, skin_factor
    integer, intent(in) :: dim, n_points, n, capacity
    real(dp), intent(in) :: x(dim, n_points), h(n_points)
    integer, intent(out) :: start(n_points + 1), neighbour(capacity)
    integer, intent(out) :: n_entries, status
    start = 1
    if (n < 0 .or. n > n_points) then
      n_entries = 0
      status = 2
      return
    end if
    call backend_find_pairs(method, kernel_name, box_factor, skin_factor, sort, x(:, 1:n), h(1:n), &
      start(1:n + 1), neighbour, n_entries, status)
  end subroutine api_find_pairs

  !> Compare a pair list (as api_find_pairs returns it) with direct search, as the case option
  !> search_check does every step: status 3 and the first difference in message if they differ.
  subroutine api_check_pairs(dim, n, n_entries, x, h, start, neighbour, status, message)
    integer, intent(in) :: dim, n, n_entries
    real(dp), intent(in) :: x(dim, n), h(n)
    integer, intent(in) :: start(n + 1), neighbour(n_entries)
    integer, intent(out) :: status
    character(len=2048), intent(out) :: message
    call backend_check_pairs(x, h, start, neighbour, status, message)
  end subroutine api_check_pairs

  !> Time a search method on fixed points (for bench/search.py): best of `repeats` wall seconds
  !> for a full search and for the local search alone; pairs counted once. The position code
  !> runs two untimed searches first, so that its kept buffers are warm as in a run.
  subroutine api_time_search(method, sort, box_factor, skin_factor, dim, n, x, h, repeats, full, local, &
      n_pairs, n_candidates, status)
    character(len=*), intent(in) :: method, sort
    real(dp), intent(in) :: box_factor, skin_factor
    integer, intent(in) :: dim, n, repeats
    real(dp), intent(in) :: x(dim, n), h(n)
    real(dp), intent(out) :: full, local, n_pairs, n_candidates
    integer, intent(out) :: status
    integer(i8) :: pairs_found, candidates_found
    call backend_time_search(method, sort, box_factor, skin_factor, x, h, repeats, full, local, &
      pairs_found, candidates_found, status)
    n_pairs = real(pairs_found, dp)
    n_candidates = real(candidates_found, dp)
  end subroutine api_time_search

  !> Where a position-code search from scratch spends its time (bench/search.py): best-of-repeats
  !> seconds of codes, sort, reorder, candidate lists and local search.
  subroutine api_time_phases(box_factor, skin_factor, dim, n, x, h, repeats, phases)
    real(dp), intent(in) :: box_factor, skin_factor
    integer, intent(in) :: dim, n, repeats
    real(dp), intent(in) :: x(dim, n), h(n)
    real(dp), intent(out) :: phases(5)
    call backend_time_phases(box_factor, skin_factor, x, h, repeats, phases)
  end subroutine api_time_phases

  !> Time the re-sort of the position codes after the particles moved from x_before to
  !> x_after (for bench/search.py): seconds, the sort used (2 insertion, 3 radix) and how many
  !> places the codes descend before sorting (0 = already sorted).
  subroutine api_time_resort(sort, box_factor, dim, n, x_before, x_after, h_max, seconds, used, descents)
    character(len=*), intent(in) :: sort
    real(dp), intent(in) :: box_factor, h_max
    integer, intent(in) :: dim, n
    real(dp), intent(in) :: x_before(dim, n), x_after(dim, n)
    real(dp), intent(out) :: seconds
    integer, intent(out) :: used, descents
    call backend_time_resort(sort, box_factor, x_before, x_after, h_max, seconds, used, descents)
  end subroutine api_time_resort

  !> The traits of material model number `index` (1 to count; count is returned for any index):
  !> its name, whether it is a solid (strength), its pressure follows the volumetric strain,
  !> it is granular, needs a loading curve, its history size, and whether it is plastic.
  subroutine api_material_traits(index, name, count, strength, volumetric, granular, loading_curve, &
      n_history, plastic)
    integer, intent(in) :: index
    character(len=16), intent(out) :: name
    integer, intent(out) :: count, n_history
    logical, intent(out) :: strength, volumetric, granular, loading_curve, plastic
    call backend_material_traits(index, name, count, strength, volumetric, granular, loading_curve, n_history, &
      plastic)
  end subroutine api_material_traits

  !> Names of the real per-particle fields of a simulation (blank-separated); id, type and
  !> material come on top as integers.
  subroutine api_field_names(handle, names, status)
    integer, intent(in) :: handle
    character(len=2048), intent(out) :: names
    integer, intent(out) :: status
    call backend_field_names(handle, names, status)
  end subroutine api_field_names

  !> One material point driven along velocity gradients L(:, :, k), k = 1..n, with time step dt:
  !> deviatoric stress (xx, yy, zz, xy, yz, zx), pressure and plastic strain after each step.
  !> leapfrog = 1 (here and in the other points): the solver's own leapfrog stages, bit for bit
  !> what a particle of an SPH run fed the same velocity gradients gets; 0 (default): explicit
  !> steps (api_backend: drive_point).
  subroutine api_material_point(model, bulk_modulus, shear_modulus, yield_stress, reference_density, dt, n, &
      velocity_gradients, stress, pressure, plastic_strain, status, leapfrog)
    character(len=*), intent(in) :: model
    real(dp), intent(in) :: bulk_modulus, shear_modulus, yield_stress, reference_density, dt
    integer, intent(in) :: n
    real(dp), intent(in) :: velocity_gradients(3, 3, n)
    real(dp), intent(out) :: stress(6, n), pressure(n), plastic_strain(n)
    integer, intent(out) :: status
    integer, intent(in), optional :: leapfrog
    call backend_material_point(model, bulk_modulus, shear_modulus, yield_stress, reference_density, dt, &
      velocity_gradients, stress, pressure, plastic_strain, status, leapfrog)
  end subroutine api_material_point

  !> One Krieg material point (pellets, thesis Papers A and C) along velocity gradients
  !> L(:, :, k), k = 1..n: deviatoric stress, pressure and volumetric strain after each step.
  !> The loading curve is (curve_strain(m), curve_pressure(m)), m = 1..n_curve >= 2.
  subroutine api_krieg_point(shear_modulus, bulk_modulus, a0, a1, a2, pressure_cutoff, n_curve, curve_strain, &
      curve_pressure, dt, n, velocity_gradients, stress, pressure, volumetric_strain, status, leapfrog)
    real(dp), intent(in) :: shear_modulus, bulk_modulus, a0, a1, a2, pressure_cutoff, dt
    integer, intent(in) :: n_curve, n
    real(dp), intent(in) :: curve_strain(n_curve), curve_pressure(n_curve), velocity_gradients(3, 3, n)
    real(dp), intent(out) :: stress(6, n), pressure(n), volumetric_strain(n)
    integer, intent(out) :: status
    integer, intent(in), optional :: leapfrog
    call backend_krieg_point(shear_modulus, bulk_modulus, a0, a1, a2, pressure_cutoff, curve_strain, &
      curve_pressure, dt, velocity_gradients, stress, pressure, volumetric_strain, status, leapfrog)
  end subroutine api_krieg_point

  !> One Drucker-Prager material point along velocity gradients L(:, :, k), k = 1..n: deviatoric
  !> stress, pressure, equivalent plastic strain and plastic volumetric strain after each step.
  !> tension_cracking: 1 (the case default) returns a state past the apex to it; 0 keeps its
  !> tension and zeroes only the deviator (the known-bad setting of the stability study).
  subroutine api_drucker_prager_point(shear_modulus, bulk_modulus, alpha, k, alpha_psi, dt, n, &
      velocity_gradients, tension_cracking, stress, pressure, plastic_strain, plastic_volume, status, leapfrog)
    real(dp), intent(in) :: shear_modulus, bulk_modulus, alpha, k, alpha_psi, dt
    integer, intent(in) :: n, tension_cracking
    real(dp), intent(in) :: velocity_gradients(3, 3, n)
    real(dp), intent(out) :: stress(6, n), pressure(n), plastic_strain(n), plastic_volume(n)
    integer, intent(out) :: status
    integer, intent(in), optional :: leapfrog
    call backend_drucker_prager_point(shear_modulus, bulk_modulus, alpha, k, alpha_psi, dt, &
      velocity_gradients, tension_cracking /= 0, stress, pressure, plastic_strain, plastic_volume, status, leapfrog)
  end subroutine api_drucker_prager_point

  !> Number of OpenMP threads the solver will use (1 without OpenMP).
  subroutine api_threads(threads)
    integer, intent(out) :: threads
    call backend_threads(threads)
  end subroutine api_threads

end module pysph_api
