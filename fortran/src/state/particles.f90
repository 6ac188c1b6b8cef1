!> The particle state: structure-of-arrays fields allocated from the case, never fixed-size.
!> Vectors are stored (dim, n) so one particle's components are adjacent in the pair loops.
!> Every array is listed once, in particle_fields, which allocates, reorders, writes and
!> restores them; a new array is added there too.
module particles
  use kinds, only: dp
  implicit none
  private
  public :: particles_t, id_order, true_density, continuity_weight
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
    ! The set's traits: which groups of fields it has (particle_fields: field_present).
    logical :: strength = .false.           !< deviatoric stress and its companions
    logical :: artificial_stress = .false.  !< the artificial stress of solids
    logical :: corrected = .false.          !< kernel-gradient correction matrices of solids
    logical :: volumetric = .false.         !< the volumetric strain history (granular models)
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
