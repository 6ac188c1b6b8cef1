!> The particle state: structure-of-arrays fields allocated from the case, never fixed-size.
!> Vectors are stored (dim, n) so one particle's components are adjacent in the pair loops.
module particles
  use kinds, only: dp
  implicit none
  private
  public :: particles_t, allocate_particles, reorder_particles, keep_particles, id_order, true_density, &
    continuity_weight
  public :: type_real, type_virtual, type_fixed

  integer, parameter :: type_real = 1      !< an ordinary particle
  integer, parameter :: type_virtual = 2   !< a wall (virtual) particle: prescribed motion, state
                                           !< extrapolated from the material next to it
  integer, parameter :: type_fixed = 3     !< held in place (a clamp); its stress still evolves

  type :: particles_t
    integer :: n = 0
    integer :: dim = 1
    ! Synchronised state at the current time.
    real(dp), allocatable :: x(:, :), v(:, :)
    real(dp), allocatable :: mass(:), rho(:), p(:), e(:), h(:), c(:)
    ! Leapfrog state: half-step values and the rates of the last evaluation.
    real(dp), allocatable :: v_half(:, :), e_half(:), rho_half(:)
    real(dp), allocatable :: a(:, :), de(:), drho(:), x_dot(:, :)
    integer, allocatable :: id(:), ptype(:), material(:)
    real(dp), allocatable :: spacing(:)   !< initial particle spacing (artificial stress reference)
    ! Solids: deviatoric stress (xx, yy, zz, xy, yz, zx) at t_n, at the half step and its rate,
    ! the velocity gradient, equivalent plastic strain and the artificial stress; per-model
    ! history variables. All zero-sized unless a material of the case needs them.
    real(dp), allocatable :: stress(:, :), stress_half(:, :), stress_rate(:, :)
    real(dp), allocatable :: grad_v(:, :, :)
    !> With a kernel-gradient correction (forces: velocity_gradient): each particle's correction
    !> matrix, C_i (3 x 3) of the linear or B_i (dim x basis) of the quadratic one, and which of
    !> them it has (correction_order: 0 none, 1 linear, 2 quadratic). Zero-sized without one.
    real(dp), allocatable :: grad_correction(:, :, :)
    integer, allocatable :: correction_order(:)
    real(dp), allocatable :: plastic_strain(:)
    real(dp), allocatable :: artificial(:, :)
    real(dp), allocatable :: history(:, :)
    ! Models whose pressure follows the logarithmic volumetric strain eps_v (compression
    ! positive; Drucker-Prager, Krieg) integrate it like the stress: at t_n, the half step and
    ! its rate -tr(grad v). Zero-sized otherwise.
    real(dp), allocatable :: volume_strain(:), volume_strain_half(:), volume_strain_rate(:)
    logical :: strength = .false.
    !> Axisymmetric (r, z): each particle is a ring, and `rho` holds the density per unit area of
    !> the (r, z) plane, eta = 2 pi r rho, so the planar SPH sums apply to it (true_density).
    logical :: axisymmetric = .false.
    !> Rings: the radial first moment k_i = sum_j (m_j/eta_j) (r_j - r_i) dW_ij/dr_i of the planar
    !> sums (1 where a gradient correction makes them exact). The hoop strain rate is
    !> k_i u_r / r_i and the hoop force its adjoint (forces: velocity_gradient, add_hoop_terms).
    real(dp), allocatable :: hoop_factor(:)
    ! Walls of virtual particles (zero-sized unless the case has them). A virtual particle has
    ! its wall's unit normal into the material, friction coefficient and opening time; a real
    ! particle next to a wall gets, at each evaluation, the normal force per unit mass the walls
    ! push it with, and the force-weighted wall normal, friction and wall velocity.
    logical :: has_walls = .false.
    real(dp), allocatable :: wall_normal(:, :), wall_friction(:), wall_open_time(:), wall_reverse_time(:)
    !> a convex corner block: its second face's normal (0 = a plain wall) and the offset from the
    !> particle to the corner's vertex (the block moves rigidly); wall_particles:wall_pair_normal
    real(dp), allocatable :: corner_normal(:, :), corner_offset(:, :)
    !> a wall that starts late rests until wall_start_time, then moves at wall_start_velocity
    real(dp), allocatable :: wall_start_time(:), wall_start_velocity(:, :)
    !> a wall that stops rests from wall_stop_time on
    real(dp), allocatable :: wall_stop_time(:)
    real(dp), allocatable :: contact_force(:), contact_normal(:, :), contact_friction(:)
    real(dp), allocatable :: contact_velocity(:, :)
  end type particles_t

contains

  subroutine allocate_particles(p, n, dim, strength, artificial_stress, n_history, walls, volumetric, corrected)
    type(particles_t), intent(out) :: p
    integer, intent(in) :: n, dim, n_history
    logical, intent(in) :: strength, artificial_stress
    logical, intent(in), optional :: walls, volumetric, corrected
    integer :: n_solid, n_wall, n_volume, n_corrected

    p%n = n
    p%dim = dim
    allocate (p%x(dim, n), p%v(dim, n), p%v_half(dim, n), p%a(dim, n), p%x_dot(dim, n))
    allocate (p%mass(n), p%rho(n), p%p(n), p%e(n), p%h(n), p%c(n))
    allocate (p%e_half(n), p%rho_half(n), p%de(n), p%drho(n), p%hoop_factor(n))
    p%hoop_factor = 1.0_dp
    allocate (p%id(n), p%ptype(n), p%material(n))
    p%strength = strength
    n_solid = 0
    if (strength) n_solid = n
    allocate (p%spacing(n))
    allocate (p%stress(6, n_solid), p%stress_half(6, n_solid), p%stress_rate(6, n_solid))
    allocate (p%grad_v(3, 3, n_solid), p%plastic_strain(n_solid))
    if (artificial_stress) then
      allocate (p%artificial(6, n_solid))
    else
      allocate (p%artificial(6, 0))
    end if
    allocate (p%history(n_history, n))
    n_corrected = 0
    if (present(corrected)) then
      if (corrected) n_corrected = n_solid
    end if
    allocate (p%grad_correction(3, 9, n_corrected), p%correction_order(n_corrected))
    p%grad_correction = 0.0_dp
    p%correction_order = 0
    n_volume = 0
    if (present(volumetric)) then
      if (volumetric) n_volume = n
    end if
    allocate (p%volume_strain(n_volume), p%volume_strain_half(n_volume), p%volume_strain_rate(n_volume))
    p%volume_strain = 0.0_dp; p%volume_strain_half = 0.0_dp; p%volume_strain_rate = 0.0_dp
    p%has_walls = .false.
    if (present(walls)) p%has_walls = walls
    n_wall = 0
    if (p%has_walls) n_wall = n
    allocate (p%wall_normal(dim, n_wall), p%wall_friction(n_wall), p%wall_open_time(n_wall))
    allocate (p%wall_reverse_time(n_wall), p%wall_start_time(n_wall), p%wall_start_velocity(dim, n_wall))
    p%wall_reverse_time = huge(1.0_dp)
    p%wall_start_time = huge(1.0_dp)
    p%wall_start_velocity = 0.0_dp
    allocate (p%wall_stop_time(n_wall))
    p%wall_stop_time = huge(1.0_dp)
    allocate (p%contact_force(n_wall), p%contact_normal(dim, n_wall), p%contact_friction(n_wall))
    allocate (p%corner_normal(dim, n_wall), p%corner_offset(dim, n_wall))
    p%corner_normal = 0.0_dp; p%corner_offset = 0.0_dp
    allocate (p%contact_velocity(dim, n_wall))
    p%wall_normal = 0.0_dp; p%wall_friction = 0.0_dp; p%wall_open_time = huge(1.0_dp)
    p%contact_force = 0.0_dp; p%contact_normal = 0.0_dp; p%contact_friction = 0.0_dp
    p%contact_velocity = 0.0_dp
    p%x = 0.0_dp; p%v = 0.0_dp; p%v_half = 0.0_dp; p%a = 0.0_dp; p%x_dot = 0.0_dp
    p%mass = 0.0_dp; p%rho = 0.0_dp; p%p = 0.0_dp; p%e = 0.0_dp; p%h = 0.0_dp; p%c = 0.0_dp
    p%e_half = 0.0_dp; p%rho_half = 0.0_dp; p%de = 0.0_dp; p%drho = 0.0_dp
    p%id = 0; p%ptype = type_real; p%material = 1
    p%spacing = 0.0_dp
    p%stress = 0.0_dp; p%stress_half = 0.0_dp; p%stress_rate = 0.0_dp; p%grad_v = 0.0_dp
    p%plastic_strain = 0.0_dp; p%artificial = 0.0_dp; p%history = 0.0_dp
  end subroutine allocate_particles

  !> Put old particle order(k) in place k, for every field (neighbours close in memory after a
  !> position-code sort). Ids travel with their particles, so output stays in id order.
  subroutine reorder_particles(p, order)
    type(particles_t), intent(inout) :: p
    integer, intent(in) :: order(:)

    p%x = p%x(:, order)
    p%v = p%v(:, order)
    p%v_half = p%v_half(:, order)
    p%a = p%a(:, order)
    p%x_dot = p%x_dot(:, order)
    p%mass = p%mass(order)
    p%rho = p%rho(order)
    p%p = p%p(order)
    p%e = p%e(order)
    p%h = p%h(order)
    p%c = p%c(order)
    p%e_half = p%e_half(order)
    p%rho_half = p%rho_half(order)
    p%de = p%de(order)
    p%drho = p%drho(order)
    p%hoop_factor = p%hoop_factor(order)
    p%id = p%id(order)
    p%ptype = p%ptype(order)
    p%material = p%material(order)
    p%spacing = p%spacing(order)
    if (p%strength) then
      p%stress = p%stress(:, order)
      p%stress_half = p%stress_half(:, order)
      p%stress_rate = p%stress_rate(:, order)
      p%grad_v = p%grad_v(:, :, order)
      p%plastic_strain = p%plastic_strain(order)
      if (size(p%artificial, 2) > 0) p%artificial = p%artificial(:, order)
      if (size(p%grad_correction, 3) > 0) then
        p%grad_correction = p%grad_correction(:, :, order)
        p%correction_order = p%correction_order(order)
      end if
    end if
    if (size(p%history, 1) > 0) p%history = p%history(:, order)
    if (size(p%volume_strain) > 0) then
      p%volume_strain = p%volume_strain(order)
      p%volume_strain_half = p%volume_strain_half(order)
      p%volume_strain_rate = p%volume_strain_rate(order)
    end if
    if (p%has_walls) then
      p%wall_normal = p%wall_normal(:, order)
      p%corner_normal = p%corner_normal(:, order)
      p%corner_offset = p%corner_offset(:, order)
      p%wall_friction = p%wall_friction(order)
      p%wall_open_time = p%wall_open_time(order)
      p%wall_reverse_time = p%wall_reverse_time(order)
      p%wall_start_time = p%wall_start_time(order)
      p%wall_start_velocity = p%wall_start_velocity(:, order)
      p%wall_stop_time = p%wall_stop_time(order)
      p%contact_force = p%contact_force(order)
      p%contact_normal = p%contact_normal(:, order)
      p%contact_friction = p%contact_friction(order)
      p%contact_velocity = p%contact_velocity(:, order)
    end if
  end subroutine reorder_particles

  !> Keep only the particles where `keep` is true (in their present order): particles that left
  !> the domain, or the wall particles of an opening that has opened, are removed.
  subroutine keep_particles(p, keep)
    type(particles_t), intent(inout) :: p
    logical, intent(in) :: keep(:)
    integer, allocatable :: order(:)
    integer :: k

    order = pack([(k, k = 1, p%n)], keep)
    call reorder_particles(p, order)
    p%n = size(order)
  end subroutine keep_particles

  !> The mass density of particle i (rho, or eta / (2 pi r) of a ring); of `value` instead of
  !> rho(i) when given (the half-step density).
  pure real(dp) function true_density(p, i, value) result(rho)
    type(particles_t), intent(in) :: p
    integer, intent(in) :: i
    real(dp), intent(in), optional :: value
    real(dp), parameter :: two_pi = 2.0_dp * acos(-1.0_dp)

    rho = p%rho(i)
    if (present(value)) rho = value
    if (p%axisymmetric) rho = rho / (two_pi * max(p%x(1, i), tiny(1.0_dp)))
  end function true_density

  !> The weight of neighbour j in the continuity sum d rho_i/dt = sum_j w_j (v_i - v_j) . grad W:
  !> m_j, or for rings the cell area m_j / eta_j (then d eta_i/dt = eta_i times the sum, a
  !> divergence that is the same for every ring of a uniform lattice, also at the axis, where
  !> eta = 2 pi r rho has a kink that the m_j-weighted sum would feel).
  pure real(dp) function continuity_weight(p, j) result(weight)
    type(particles_t), intent(in) :: p
    integer, intent(in) :: j

    if (p%axisymmetric) then
      weight = p%mass(j) / p%rho(j)
    else
      weight = p%mass(j)
    end if
  end function continuity_weight

  !> Particle indices in increasing id order: output is written in id order whatever the
  !> storage order (position-code sorting) and after removals (ids then have gaps).
  function id_order(p) result(order)
    type(particles_t), intent(in) :: p
    integer, allocatable :: order(:), slot(:)
    integer :: i

    if (p%n == 0) then
      allocate (order(0))
      return
    end if
    allocate (slot(maxval(p%id)))
    slot = 0
    do i = 1, p%n
      slot(p%id(i)) = i
    end do
    order = pack(slot, slot > 0)
  end function id_order

end module particles
