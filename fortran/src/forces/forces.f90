!> The SPH sums of the equations of motion.
!> Momentum with the full stress tensor sigma = -p I + s (thesis Eq. 12; Libersky & Petschek
!> 1991), Monaghan's artificial viscosity (Monaghan 1992) and artificial stress (Monaghan 2000,
!> Gray, Monaghan & Swift 2001):
!>   dv_i^a/dt = sum_j m_j (sigma_i^ab/rho_i^2 + sigma_j^ab/rho_j^2 - Pi_ij delta^ab
!>               + f_ij^n (R_i^ab + R_j^ab)) dW_ij/dx_i^b
!>   de_i/dt   = -1/2 sum_j m_j (same bracket)^ab (v_i - v_j)^a dW_ij/dx_i^b
!>   Pi_ij = (-alpha c_ij mu_ij + beta mu_ij^2) / rho_ij when v_ij . x_ij < 0, else 0,
!>   mu_ij = h_ij v_ij . x_ij / (r_ij^2 + eta^2 h_ij^2),  f_ij = W_ij / W(spacing, h_ij).
!> For a gas (s = 0) these are Liu & Liu's (2003) Eqs. 4.42-4.43. The velocity gradient for the
!> strain and rotation rates (thesis Eqs. 8-10): L_i^ab = sum_j m_j/rho_j (v_j - v_i)^a dW_ij/dx_i^b.
!> Mirror images across walls enter every sum as extra neighbours (mirror_walls). A uniform body
!> force (gravity) is added to every acceleration; fixed particles ignore their acceleration.
!> The viscosity's formulas and the account of the rings' terms are in the modules viscosity and
!> axisymmetric; what is evaluated once a pair is written here, where gfortran can inline it.
module forces
  use kinds, only: dp
  use parallel_config, only: parallel_light, parallel_pairs
  use pair_list, only: pair_list_t
  use particles, only: particles_t, type_virtual, true_density, continuity_weight
  use wall_particles, only: add_contact, finish_contacts, wall_pair_normal
  use case_type, only: sph_settings_t, correction_none, correction_linear, correction_quadratic
  use mirror_walls, only: wall_pairs_t, mirror_vector, mirror_tensor, x_image
  use kernel, only: kernel_w
  use stress_tensor, only: to_matrix, principal_axes
  use linalg, only: basis_size, quadratic_basis, quadratic_gradient, add_outer, invert_general, invert, &
    drop_shear
  use viscosity, only: reconstructed_viscosity, reconstructed_approach
  use axisymmetric, only: add_hoop_terms, hoop_share
  implicit none
  private
  public :: momentum_and_energy, xsph_velocity, velocity_gradient, compute_artificial_stress, plain_pairs

  !> What the momentum sweep reads for every particle besides the particles: sigma / rho^2, the
  !> kernel references of the artificial stress, m / rho (for the fused gradient sums), and the
  !> options that choose the loops.
  type :: sweep_t
    real(dp), allocatable :: a(:, :), w_ref(:), volume(:)
    logical :: artificial = .false.      !< Monaghan's artificial stress
    logical :: corrected = .false.       !< corrected kernel gradients
    logical :: reconstructed = .false.   !< the viscosity on the reconstructed approach
    logical :: plain = .false.           !< add_plain_pairs
    logical :: fuse = .false.            !< the velocity gradient's pair sums in the same sweep
  end type sweep_t

  !> One particle's sums while its pairs are swept: acceleration and energy rate, the wall
  !> contact sums (wall_particles: add_contact), the wall pairs' acceleration (kept only when the
  !> walls push on balance), and the rings' viscous hoop stress from particles and from walls.
  type :: particle_sums_t
    real(dp) :: acc(3) = 0.0_dp, de = 0.0_dp, contact(9) = 0.0_dp, wall_acc(3) = 0.0_dp
    real(dp) :: hoop_q = 0.0_dp, wall_q = 0.0_dp
  end type particle_sums_t

  !> One particle's sums of velocity_gradient, with the options they are taken under.
  type :: gradient_sums_t
    real(dp) :: grad(3, 3) = 0.0_dp, moment(3, 3) = 0.0_dp   !< L_i and the linear correction's moments
    real(dp) :: divergence = 0.0_dp   !< the density rate's sum (continuity)
    real(dp) :: moment_r = 0.0_dp     !< rings: the radial first moment k_i (axisymmetric)
    integer :: correction = correction_none
    logical :: continuity = .false.
    logical :: quadratic = .false.    !< particle i's quadratic fit is used
  end type gradient_sums_t

contains

  !> Whether the pair sums of momentum_and_energy and velocity_gradient take the plain loops
  !> (add_plain_pairs, add_plain_gradient): Cartesian particles, no gradient correction, no wall
  !> particles. Where they do, one sweep can do both (momentum_and_energy's gradient_sums).
  pure logical function plain_pairs(p)
    type(particles_t), intent(in) :: p
    plain_pairs = .not. (p%axisymmetric .or. p%corrected .or. p%has_walls)
  end function plain_pairs

  !> m_j / rho_j once a particle, not once a pair: a division is the costliest step of a sum.
  subroutine particle_volumes(p, volume)
    type(particles_t), intent(in) :: p
    real(dp), intent(out) :: volume(:)
    integer :: i

    !$omp parallel do default(none) shared(p, volume) private(i) schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      volume(i) = p%mass(i) / p%rho(i)
    end do
    !$omp end parallel do
  end subroutine particle_volumes

  !> sigma/rho^2 of each particle as (xx, yy, zz, xy, yz, zx).
  subroutine stress_over_rho2(p, a)
    type(particles_t), intent(in) :: p
    real(dp), intent(out) :: a(:, :)
    integer :: i

    !$omp parallel do default(none) shared(p, a) private(i) schedule(static) if(p%n >= parallel_light)
    do i = 1, p%n
      a(:, i) = 0.0_dp
      a(1:3, i) = -p%p(i)
      if (p%strength) a(:, i) = a(:, i) + p%stress(:, i)
      a(:, i) = a(:, i) / p%rho(i)**2
    end do
    !$omp end parallel do
  end subroutine stress_over_rho2

  !> With `gradient_sums` (only where plain_pairs holds), the same sweep over the pairs
  !> also sums the velocity gradient's pair part into p%grad_v and minus its divergence into
  !> p%drho, for velocity_gradient to finish (pair_sums_done): one pass over the pair list
  !> instead of two, in the same order, so the sums are the same to the last bit.
  subroutine momentum_and_energy(pairs, wall_pairs, sph, kernel_id, gravity, gradient_sums, p)
    type(pair_list_t), intent(in) :: pairs
    type(wall_pairs_t), intent(in) :: wall_pairs
    type(sph_settings_t), intent(in) :: sph
    integer, intent(in) :: kernel_id
    real(dp), intent(in) :: gravity(3)
    logical, intent(in) :: gradient_sums
    type(particles_t), intent(inout) :: p
    type(sweep_t) :: sweep

    call prepare_sweep(p, sph, kernel_id, gradient_sums, sweep)
    call sweep_pairs(pairs, wall_pairs, sph, gravity, sweep, p)
  end subroutine momentum_and_energy

  !> Every particle's pairs: the plain loop (add_plain_pairs) for Cartesian particles without
  !> corrections or wall particles, else the general one (add_neighbour_pairs); then the mirror
  !> images.
  subroutine sweep_pairs(pairs, wall_pairs, sph, gravity, sweep, p)
    type(pair_list_t), intent(in) :: pairs
    type(wall_pairs_t), intent(in) :: wall_pairs
    type(sph_settings_t), intent(in) :: sph
    real(dp), intent(in) :: gravity(3)
    type(sweep_t), intent(in) :: sweep
    type(particles_t), intent(inout) :: p
    type(particle_sums_t) :: sums
    real(dp) :: grad_v(3, 3), divergence
    integer :: i

    !$omp parallel do default(none) shared(pairs, wall_pairs, sph, p, sweep, gravity) &
    !$omp private(i, sums, grad_v, divergence) schedule(static) if(p%n >= parallel_pairs)
    do i = 1, p%n
      if (p%has_walls) then
        if (p%ptype(i) == type_virtual) then
          p%a(:, i) = 0.0_dp
          p%de(i) = 0.0_dp
          cycle
        end if
      end if
      sums = particle_sums_t()
      if (sweep%plain) then
        grad_v = 0.0_dp
        divergence = 0.0_dp
        call add_plain_pairs(i, pairs, sweep, sph, p, sums%acc, sums%de, grad_v, divergence)
        if (sweep%fuse) then
          p%grad_v(:, :, i) = grad_v
          p%drho(i) = -divergence
        end if
      else
        call add_neighbour_pairs(i, pairs, sweep, sph, p, sums)
      end if
      if (wall_pairs%start(i + 1) > wall_pairs%start(i)) call add_image_pairs(i, wall_pairs, sweep, sph, p, sums)
      call finish_particle(i, gravity, sums, p)
    end do
    !$omp end parallel do
  end subroutine sweep_pairs

  !> Particle i's rates from its sums: a wall only pushes (if on balance its pairs would pull
  !> the particle, it lets go), the rings' hoop terms, gravity, the wall contact.
  pure subroutine finish_particle(i, gravity, sums, p)
    integer, intent(in) :: i
    real(dp), intent(in) :: gravity(3)
    type(particle_sums_t), intent(inout) :: sums
    type(particles_t), intent(inout) :: p
    integer :: dim

    dim = p%dim
    if (sums%contact(1) > 0.0_dp) then
      sums%acc(1:dim) = sums%acc(1:dim) + sums%wall_acc(1:dim)
      sums%hoop_q = sums%hoop_q + sums%wall_q
    end if
    if (p%axisymmetric) call add_hoop_terms(i, p, sums%acc, sums%de, sums%contact, sums%hoop_q)
    p%a(1:dim, i) = sums%acc(1:dim) + gravity(1:dim)
    p%de(i) = sums%de
    if (p%has_walls) call finish_contacts(i, dim, sums%contact, p)
  end subroutine finish_particle

  !> What the momentum sweep reads besides the particles, made once a step.
  subroutine prepare_sweep(p, sph, kernel_id, gradient_sums, sweep)
    type(particles_t), intent(in) :: p
    type(sph_settings_t), intent(in) :: sph
    integer, intent(in) :: kernel_id
    logical, intent(in) :: gradient_sums
    type(sweep_t), intent(out) :: sweep
    integer :: i

    allocate (sweep%a(6, p%n))
    call stress_over_rho2(p, sweep%a)
    sweep%artificial = p%artificial_stress
    sweep%corrected = p%corrected
    sweep%reconstructed = reconstructed_viscosity(sph, p)
    ! Cartesian particles, no correction, no wall particles: add_plain_pairs
    sweep%plain = plain_pairs(p) .and. .not. sweep%reconstructed
    ! (velocity_gradient uses its own pair loop wherever this one is not plain)
    sweep%fuse = gradient_sums .and. sweep%plain .and. p%strength
    if (sweep%fuse) then
      allocate (sweep%volume(p%n))
      call particle_volumes(p, sweep%volume)
    else
      allocate (sweep%volume(0))
    end if
    allocate (sweep%w_ref(p%n))
    if (sweep%artificial) then
      do i = 1, p%n
        sweep%w_ref(i) = kernel_w(kernel_id, p%dim, p%spacing(i), p%h(i))
      end do
    end if
  end subroutine prepare_sweep

  !> Particle i's pairs in the general form: rings, corrected gradients, wall particles.
  pure subroutine add_neighbour_pairs(i, pairs, sweep, sph, p, sums)
    integer, intent(in) :: i
    type(pair_list_t), intent(in) :: pairs
    type(sweep_t), intent(in) :: sweep
    type(sph_settings_t), intent(in) :: sph
    type(particles_t), intent(in) :: p
    type(particle_sums_t), intent(inout) :: sums
    integer :: j, k, dim
    real(dp) :: part_i(6), part_j(6), bracket(6), f_n, grad(3), grad_j(3), d_ij(3)

    dim = p%dim
    do k = pairs%start(i), pairs%start(i + 1) - 1
      j = pairs%neighbour(k)
      if (p%axisymmetric) then
        ! rings: (r_j sigma_i + r_i sigma_j) / (eta_i eta_j) (axisymmetric: add_hoop_terms)
        part_i = sweep%a(:, i) * (p%rho(i) / p%rho(j)) * p%x(1, j)
        part_j = sweep%a(:, j) * (p%rho(j) / p%rho(i)) * p%x(1, i)
      else
        part_i = sweep%a(:, i)
        part_j = sweep%a(:, j)
      end if
      if (sweep%artificial) then
        f_n = stress_factor(pairs%w(k) * 2.0_dp / (sweep%w_ref(i) + sweep%w_ref(j)), sph%artificial_stress_exponent)
        if (p%axisymmetric) then
          part_i = part_i + f_n * p%artificial(:, i) * p%x(1, j)
          part_j = part_j + f_n * p%artificial(:, j) * p%x(1, i)
        else
          part_i = part_i + f_n * p%artificial(:, i)
          part_j = part_j + f_n * p%artificial(:, j)
        end if
      end if
      bracket = part_i + part_j
      grad(1:dim) = pairs%gradient_factor(k) * (p%x(1:dim, i) - p%x(1:dim, j))
      if (sweep%corrected) then
        ! Each particle's stress acts through its own corrected gradient (Bonet & Lok 1999):
        ! dv_i/dt = sum_j m_j (a_i g_ij - a_j g_ji), the transpose of the corrected velocity
        ! gradient; the pair force stays antisymmetric, so momentum and energy are conserved.
        d_ij(1:dim) = p%x(1:dim, j) - p%x(1:dim, i)
        grad_j(1:dim) = -corrected_gradient(p, j, -d_ij(1:dim), pairs%w(k), -grad(1:dim), dim)
        grad(1:dim) = corrected_gradient(p, i, d_ij(1:dim), pairs%w(k), grad(1:dim), dim)
      end if
      if (p%has_walls) then
        if (p%ptype(j) == type_virtual) then
          call add_wall_pair(i, j, p%v(1:dim, j), wall_pair_normal(p, i, j), bracket, grad(1:dim), sph, p, sweep, &
            sums)
          cycle
        end if
      end if
      if (sweep%corrected) then
        call add_pair(i, j, p%v(1:dim, j), part_i, grad(1:dim), p, sph, sweep, sums%acc, sums%de, part_j, &
          grad_j(1:dim), hoop_q=sums%hoop_q)
      else
        call add_pair(i, j, p%v(1:dim, j), bracket, grad(1:dim), p, sph, sweep, sums%acc, sums%de, &
          hoop_q=sums%hoop_q)
      end if
    end do
  end subroutine add_neighbour_pairs

  !> Particle i's mirror images across walls and the axis (mirror_walls).
  pure subroutine add_image_pairs(i, wall_pairs, sweep, sph, p, sums)
    integer, intent(in) :: i
    type(wall_pairs_t), intent(in) :: wall_pairs
    type(sweep_t), intent(in) :: sweep
    type(sph_settings_t), intent(in) :: sph
    type(particles_t), intent(in) :: p
    type(particle_sums_t), intent(inout) :: sums
    integer :: j, k, dim
    real(dp) :: v_j(3), a_j(6), r_j(6), bracket(6), f_n, grad(3), image(3), n_j(3), acc_pair(3)

    dim = p%dim
    do k = wall_pairs%start(i), wall_pairs%start(i + 1) - 1
      j = wall_pairs%neighbour(k)
      grad(1:dim) = wall_pairs%dwdx(1:dim, k)
      image(1:dim) = x_image(wall_pairs%maps(wall_pairs%wall(k)), p%x(1:dim, j), dim)
      ! an image's own correction matrix is close to i's next to the plane: i's is used for both
      if (sweep%corrected) grad(1:dim) = corrected_gradient(p, i, image(1:dim) - p%x(1:dim, i), wall_pairs%w(k), &
        grad(1:dim), dim)
      associate (wall => wall_pairs%maps(wall_pairs%wall(k)))
        v_j(1:dim) = mirror_vector(wall, p%v(1:dim, j), dim)
        a_j = mirror_tensor(wall, sweep%a(:, j))
        if (p%axisymmetric) then
          ! the image's radius is signed: across the axis r sigma continues as an odd function
          bracket = sweep%a(:, i) * (p%rho(i) / p%rho(j)) * image(1) + a_j * (p%rho(j) / p%rho(i)) * p%x(1, i)
        else
          bracket = sweep%a(:, i) + a_j
        end if
        if (sweep%artificial) then
          r_j = mirror_tensor(wall, p%artificial(:, j))
          f_n = stress_factor(wall_pairs%w(k) * 2.0_dp / (sweep%w_ref(i) + sweep%w_ref(j)), &
            sph%artificial_stress_exponent)
          if (p%axisymmetric) then
            bracket = bracket + f_n * (p%artificial(:, i) * image(1) + r_j * p%x(1, i))
          else
            bracket = bracket + f_n * (p%artificial(:, i) + r_j)
          end if
        end if
        if (p%has_walls) then
          if (p%ptype(j) == type_virtual) then
            ! the mirror image of a wall particle is a wall particle (a floor across the axis)
            n_j = 0.0_dp
            n_j(1:dim) = mirror_vector(wall, p%wall_normal(1:dim, j), dim)
            call add_wall_pair(i, j, v_j(1:dim), n_j, bracket, grad(1:dim), sph, p, sweep, sums, image(1:dim))
            cycle
          end if
        end if
      end associate
      if (p%axisymmetric) then
        if (image(1) < 0.0_dp) then
          acc_pair(1:dim) = p%mass(j) * tensor_times(bracket, grad(1:dim), dim)
          sums%de = sums%de - 0.5_dp * dot_product(p%v(1:dim, i) + v_j(1:dim), acc_pair(1:dim))
        end if
      end if
      call add_pair(i, j, v_j(1:dim), bracket, grad(1:dim), p, sph, sweep, sums%acc, sums%de, &
        image_of_x=image(1:dim), hoop_q=sums%hoop_q)
    end do
  end subroutine add_image_pairs

  !> A pair with a wall particle j (or its image at `image_of_x`) moving at v_wall, of normal
  !> n_j into the material: the wall moves relative to i only along its normal (free slip;
  !> friction comes later, wall_particles), and its stress is the mirror image of the
  !> material's. What the pair pushes with goes into the contact sums.
  pure subroutine add_wall_pair(i, j, v_wall, n_j, bracket, grad, sph, p, sweep, sums, image_of_x)
    integer, intent(in) :: i, j
    type(particles_t), intent(in) :: p
    real(dp), intent(in) :: v_wall(p%dim), n_j(3), grad(p%dim)
    real(dp), intent(inout) :: bracket(6)
    type(sph_settings_t), intent(in) :: sph
    type(sweep_t), intent(in) :: sweep
    type(particle_sums_t), intent(inout) :: sums
    real(dp), intent(in), optional :: image_of_x(p%dim)
    real(dp) :: v_j(3), acc_pair(3), push
    integer :: dim

    dim = p%dim
    v_j(1:dim) = p%v(1:dim, i) + dot_product(v_wall(1:dim) - p%v(1:dim, i), n_j(1:dim)) * n_j(1:dim)
    acc_pair = 0.0_dp
    call drop_shear(bracket, n_j)
    call add_pair(i, j, v_j(1:dim), bracket, grad, p, sph, sweep, acc_pair, sums%de, image_of_x=image_of_x, &
      hoop_q=sums%wall_q)
    push = dot_product(acc_pair(1:dim), n_j(1:dim))
    sums%wall_acc(1:dim) = sums%wall_acc(1:dim) + wall_part(acc_pair, push, n_j, p%wall_friction(j), dim)
    call add_contact(push, n_j, p%wall_friction(j), v_wall, dim, sums%contact)
  end subroutine add_wall_pair

  !> The pair sums of momentum_and_energy for Cartesian particles without gradient correction
  !> or wall particles, the common case (the Taylor bar spends most of its time here): the same
  !> terms as the general loop with add_pair, without its per-pair tests for rings, corrections
  !> and wall particles. (A branch-free artificial viscosity, min(vr, 0), measured 4 % slower.)
  !> With the sweep's `fuse`, also the pair sums of add_plain_gradient, term for term in the same
  !> order (dv = v_j - v_i = -v_ij exactly): L_i += m_j/rho_j dv (x) grad_i W_ij and the
  !> divergence sum m_j dv . grad_i W_ij.
  pure subroutine add_plain_pairs(i, pairs, sweep, sph, p, acc, de, grad_v, divergence)
    integer, intent(in) :: i
    type(pair_list_t), intent(in) :: pairs
    type(sweep_t), intent(in) :: sweep
    type(sph_settings_t), intent(in) :: sph
    type(particles_t), intent(in) :: p
    real(dp), intent(inout) :: acc(3), de, grad_v(3, 3), divergence
    integer :: j, k, dim, c, b
    real(dp) :: bracket(6), x_ij(3), v_ij(3), grad(3), force(3), vr, pi_ij, f_n, eta2, weight, h_ij, d, t

    dim = p%dim
    eta2 = sph%eta**2
    x_ij = 0.0_dp
    v_ij = 0.0_dp
    grad = 0.0_dp
    associate (a => sweep%a, w_ref => sweep%w_ref, volume => sweep%volume)
    do k = pairs%start(i), pairs%start(i + 1) - 1
      j = pairs%neighbour(k)
      bracket = a(:, i) + a(:, j)
      if (sweep%artificial) then
        f_n = stress_factor(pairs%w(k) * 2.0_dp / (w_ref(i) + w_ref(j)), sph%artificial_stress_exponent)
        bracket = bracket + f_n * (p%artificial(:, i) + p%artificial(:, j))
      end if
      x_ij(1:dim) = p%x(1:dim, i) - p%x(1:dim, j)
      v_ij(1:dim) = p%v(1:dim, i) - p%v(1:dim, j)
      grad = pairs%gradient_factor(k) * x_ij
      if (sweep%fuse) then
        weight = volume(j)
        divergence = divergence - p%mass(j) * (v_ij(1) * grad(1) + v_ij(2) * grad(2) + v_ij(3) * grad(3))
        do b = 1, 3
          do c = 1, 3
            grad_v(c, b) = grad_v(c, b) - weight * v_ij(c) * grad(b)
          end do
        end do
      end if
      ! Monaghan's artificial viscosity on approaching pairs: viscosity's monaghan_viscosity,
      ! written out (as a call from this module it cost the Taylor bar 2 % more instructions)
      vr = v_ij(1) * x_ij(1) + v_ij(2) * x_ij(2) + v_ij(3) * x_ij(3)
      if (vr < 0.0_dp) then
        h_ij = 0.5_dp * (p%h(i) + p%h(j))
        d = x_ij(1)**2 + x_ij(2)**2 + x_ij(3)**2 + eta2 * h_ij * h_ij
        t = h_ij * vr
        pi_ij = t * (sph%beta * t - sph%alpha * (0.5_dp * (p%c(i) + p%c(j))) * d) / &
          (d * d * (0.5_dp * (p%rho(i) + p%rho(j))))
        bracket(1:3) = bracket(1:3) - pi_ij
      end if
      force(1) = bracket(1) * grad(1) + bracket(4) * grad(2) + bracket(6) * grad(3)
      force(2) = bracket(4) * grad(1) + bracket(2) * grad(2) + bracket(5) * grad(3)
      force(3) = bracket(6) * grad(1) + bracket(5) * grad(2) + bracket(3) * grad(3)
      acc = acc + p%mass(j) * force
      de = de - 0.5_dp * p%mass(j) * (v_ij(1) * force(1) + v_ij(2) * force(2) + v_ij(3) * force(3))
    end do
    end associate
  end subroutine add_plain_pairs

  !> Monaghan's artificial-stress factor f_ij^n = (W_ij / W(dx))^n (Monaghan 2000; Gray et al.
  !> 2001). A whole exponent (the usual n = 4) is taken by multiplication: a real power is a
  !> library call per pair.
  pure real(dp) function stress_factor(ratio, exponent) result(f)
    real(dp), intent(in) :: ratio, exponent

    if (exponent == aint(exponent) .and. abs(exponent) < 64.0_dp) then
      f = ratio**nint(exponent)
    else
      f = ratio**exponent
    end if
  end function stress_factor

  !> What a wall pair's force contributes. A frictionless wall keeps the whole pair force of the
  !> shear-free bracket: its tangential part is no traction but the along-wall gradient of the
  !> normal stresses (without it the column next to a wall carries 20% less of its weight; see
  !> tests/test_axisymmetric.py). On a wall with friction the tangential interaction is Coulomb's
  !> law alone (apply_wall_friction), so only the normal part is kept: the tangential pair forces
  !> of a block sliding over the wall lattice would resist sliding beyond mu N (measured: 16% too
  !> little acceleration at mu = 0.5; tests/test_walls.py).
  pure function wall_part(force, push, n, friction, dim) result(kept)
    real(dp), intent(in) :: force(3), push, n(3), friction
    integer, intent(in) :: dim
    real(dp) :: kept(dim)

    if (friction > 0.0_dp) then
      kept(1:dim) = push * n(1:dim)
    else
      kept(1:dim) = force(1:dim)
    end if
  end function wall_part

  !> One neighbour's contribution to particle i's acceleration and energy rate. The neighbour is
  !> particle j, or its mirror image (then v_j and x are the image's).
  !> With `bracket_j` and `grad_j` (the corrected form), `bracket` is i's part acting through
  !> `grad` and `bracket_j` j's part through `grad_j`; the viscous term is split between them.
  pure subroutine add_pair(i, j, v_j, bracket, grad, p, sph, sweep, acc, de, bracket_j, grad_j, image_of_x, hoop_q)
    integer, intent(in) :: i, j
    type(particles_t), intent(in) :: p
    ! explicit shapes: the pair's arrays pass as addresses, without a descriptor made per call
    real(dp), intent(in) :: v_j(p%dim), grad(p%dim)
    real(dp), intent(inout) :: bracket(6)
    type(sph_settings_t), intent(in) :: sph
    type(sweep_t), intent(in) :: sweep
    real(dp), intent(inout) :: acc(3), de
    real(dp), intent(in), optional :: bracket_j(6), grad_j(p%dim)
    real(dp), intent(in), optional :: image_of_x(p%dim)
    real(dp), intent(inout), optional :: hoop_q
    real(dp) :: x_ij(3), v_ij(3), vr, h_ij, mu, pi_ij, force(3), other(6), g_r
    integer :: dim

    dim = p%dim
    if (present(image_of_x)) then
      x_ij(1:dim) = p%x(1:dim, i) - image_of_x
    else
      x_ij(1:dim) = p%x(1:dim, i) - p%x(1:dim, j)
    end if
    v_ij(1:dim) = p%v(1:dim, i) - v_j
    vr = dot_product(v_ij(1:dim), x_ij(1:dim))
    ! with the reconstruction only the approach left after it counts, and only where the pair
    ! also approaches (vr < 0): the viscous work stays dissipative
    if (vr < 0.0_dp .and. sweep%reconstructed) &
      vr = min(0.0_dp, reconstructed_approach(i, j, v_ij(1:dim), x_ij(1:dim), p, dim, present(image_of_x)))
    pi_ij = 0.0_dp
    if (vr < 0.0_dp) then
      ! Monaghan's Pi_ij, written here rather than called: once a pair, inlined it costs a
      ! seventh less of this sweep (the formula is viscosity's; a ring's form is scaled as the
      ! stress bracket, rho_ij / (eta_i eta_j), with the pair's mean radius (r_i + r_j) / 2, an
      ! image's unsigned, so that the pair force stays antisymmetric and its work, all of it in
      ! de, is never positive)
      h_ij = 0.5_dp * (p%h(i) + p%h(j))
      mu = h_ij * vr / (dot_product(x_ij(1:dim), x_ij(1:dim)) + sph%eta**2 * h_ij * h_ij)
      if (p%axisymmetric) then
        pi_ij = (-sph%alpha * 0.5_dp * (p%c(i) + p%c(j)) * mu + sph%beta * mu * mu) * &
          0.5_dp * (true_density(p, i) + true_density(p, j)) / (p%rho(i) * p%rho(j)) * &
          0.5_dp * (p%x(1, i) + p%x(1, j))
        ! the radial part of the viscosity for the viscous hoop stress (axisymmetric)
        if (present(hoop_q)) then
          if (present(bracket_j)) then
            g_r = 0.5_dp * (grad(1) + grad_j(1))
          else
            g_r = grad(1)
          end if
          hoop_q = hoop_q + hoop_share(p%v(1, i) / p%x(1, i), v_ij(1), x_ij(1)) * p%mass(j) * pi_ij * &
            (p%x(1, j) - p%x(1, i)) / (p%x(1, i) + p%x(1, j)) * g_r
        end if
      else
        pi_ij = (-sph%alpha * 0.5_dp * (p%c(i) + p%c(j)) * mu + sph%beta * mu * mu) / (0.5_dp * (p%rho(i) + p%rho(j)))
      end if
    end if
    if (present(bracket_j)) then
      bracket(1:3) = bracket(1:3) - 0.5_dp * pi_ij
      other = bracket_j
      other(1:3) = other(1:3) - 0.5_dp * pi_ij
      force(1:dim) = tensor_times(bracket, grad, dim) + tensor_times(other, grad_j, dim)
    else
      bracket(1:3) = bracket(1:3) - pi_ij
      force(1:dim) = tensor_times(bracket, grad, dim)
    end if
    acc(1:dim) = acc(1:dim) + p%mass(j) * force(1:dim)
    de = de - 0.5_dp * p%mass(j) * dot_product(v_ij(1:dim), force(1:dim))
  end subroutine add_pair

  !> L_i^ab = sum_j m_j / rho_j (v_j - v_i)^a g_ij^b, mirror images included, with g_ij the
  !> kernel gradient grad_i W_ij or, with a correction, the corrected gradient of
  !> corrected_gradient:
  !> - linear: g_ij = C_i^T grad_i W_ij with C_i the inverse of M_i^cb = sum_j m_j/rho_j
  !>   (x_j - x_i)^c dW_ij/dx_i^b (Randles & Libersky 1996; Bonet & Lok 1999): exact for linear
  !>   velocity fields also where a free surface cuts the support (uncorrected, a surface
  !>   particle of a bent plate sees two thirds of its bending strain rate at 6 particles across,
  !>   h = 1.3 dx);
  !> - quadratic: g_ij = B_i P(x_j - x_i) W_ij, the gradient rows of the kernel-weighted least
  !>   squares fit of a quadratic polynomial P (B_i = first dim rows of A_i^-1, A_i = sum_j
  !>   m_j/rho_j W_ij P P^T): exact for quadratic fields. The linear correction leaves a surface
  !>   particle of a bent plate with the strain of a fibre about a third of a spacing further in
  !>   (13 % less bending strain at 6 particles across, h = 1.3 dx), which makes the plate soft.
  !> The per-particle matrices are kept for the momentum equation (momentum_and_energy), whose
  !> pair force is the transpose of this gradient. A particle whose moment matrix is singular
  !> (too few neighbours) falls back to the linear, then to no correction.
  !> With `continuity`, the same pass also gives the density rate of density:continuity_rate
  !> (uncorrected kernel gradients, m_j weights; cell areas m_j/eta_j for rings), which saves
  !> solids a sweep over the pairs.
  !> With `pair_sums_done`, momentum_and_energy(gradient_sums) has already summed the pairs of
  !> the plain case into p%grad_v and p%drho; the mirror images and the rest are added here.
  subroutine velocity_gradient(pairs, wall_pairs, correction, continuity, pair_sums_done, p)
    type(pair_list_t), intent(in) :: pairs
    type(wall_pairs_t), intent(in) :: wall_pairs
    integer, intent(in) :: correction
    logical, intent(in) :: continuity, pair_sums_done
    type(particles_t), intent(inout) :: p
    type(gradient_sums_t) :: sums
    real(dp), allocatable :: volume(:)
    logical :: plain
    integer :: i

    ! Cartesian particles, no correction, no wall particles: add_plain_gradient
    plain = plain_pairs(p) .and. correction == correction_none
    allocate (volume(p%n))
    ! (after the momentum sweep's pair sums only the mirror images need them)
    if (.not. (plain .and. pair_sums_done) .or. wall_pairs%n_entries > 0) call particle_volumes(p, volume)
    !$omp parallel do default(none) shared(pairs, wall_pairs, p, correction, continuity, plain, volume, &
    !$omp pair_sums_done) private(i, sums) schedule(static)
    do i = 1, p%n
      if (correction /= correction_none) p%correction_order(i) = correction_none
      if (p%has_walls) then
        if (p%ptype(i) == type_virtual) then
          p%grad_v(:, :, i) = 0.0_dp
          if (continuity) p%drho(i) = 0.0_dp
          cycle
        end if
      end if
      sums = gradient_sums_t(correction=correction, continuity=continuity)
      if (correction == correction_quadratic) call fit_quadratic(i, pairs, wall_pairs, volume, p, sums%quadratic)
      if (plain .and. pair_sums_done) then
        sums%grad = p%grad_v(:, :, i)
        if (continuity) then
          sums%divergence = -p%drho(i)
        else
          p%drho(i) = 0.0_dp     ! the momentum sweep's divergence is not a rate here
        end if
      else if (plain) then
        call add_plain_gradient(i, pairs, continuity, p, volume, sums%grad, sums%divergence)
      else
        call add_gradient_pairs(i, pairs, volume, p, sums)
      end if
      call add_image_gradient(i, wall_pairs, volume, p, sums)
      call finish_gradient(i, sums, p)
    end do
    !$omp end parallel do
  end subroutine velocity_gradient

  !> The quadratic least-squares moments of particle i, inverted into its gradient weights
  !> (p%grad_correction); `fitted` is false where the moment matrix is singular.
  pure subroutine fit_quadratic(i, pairs, wall_pairs, volume, p, fitted)
    integer, intent(in) :: i
    type(pair_list_t), intent(in) :: pairs
    type(wall_pairs_t), intent(in) :: wall_pairs
    real(dp), intent(in) :: volume(:)
    type(particles_t), intent(inout) :: p
    logical, intent(out) :: fitted
    real(dp) :: fit(9, 9), basis(9), dx(3)
    integer :: j, k, dim, nb

    dim = p%dim
    nb = basis_size(dim)
    fit = 0.0_dp
    do k = pairs%start(i), pairs%start(i + 1) - 1
      j = pairs%neighbour(k)
      basis(1:nb) = quadratic_basis((p%x(1:dim, j) - p%x(1:dim, i)) / p%h(i), dim)
      call add_outer(fit, basis, volume(j) * pairs%w(k), nb)
    end do
    do k = wall_pairs%start(i), wall_pairs%start(i + 1) - 1
      j = wall_pairs%neighbour(k)
      dx(1:dim) = x_image(wall_pairs%maps(wall_pairs%wall(k)), p%x(1:dim, j), dim) - p%x(1:dim, i)
      basis(1:nb) = quadratic_basis(dx(1:dim) / p%h(i), dim)
      call add_outer(fit, basis, volume(j) * wall_pairs%w(k), nb)
    end do
    call invert_general(fit, nb, fitted)
    if (fitted) then
      p%grad_correction(1:dim, 1:nb, i) = fit(1:dim, 1:nb) / p%h(i)
      p%correction_order(i) = correction_quadratic
    end if
  end subroutine fit_quadratic

  !> Particle i's pairs in the general form (rings, corrections, wall particles) into its sums.
  !> The sums and options are copied to locals for the loop: through the record, the loop took
  !> 8 % more instructions (measured with callgrind on the column collapse).
  pure subroutine add_gradient_pairs(i, pairs, volume, p, sums)
    integer, intent(in) :: i
    type(pair_list_t), intent(in) :: pairs
    real(dp), intent(in) :: volume(:)
    type(particles_t), intent(in) :: p
    type(gradient_sums_t), intent(inout) :: sums
    real(dp) :: dv(3), dx(3), gw(3), n(3), grad(3, 3), moment(3, 3), divergence, moment_r, weight
    integer :: j, k, dim, nb
    logical :: continuity, quadratic, corrected

    dim = p%dim
    nb = basis_size(dim)
    dv = 0.0_dp
    dx = 0.0_dp
    gw = 0.0_dp
    grad = sums%grad
    moment = sums%moment
    divergence = sums%divergence
    moment_r = sums%moment_r
    continuity = sums%continuity
    quadratic = sums%quadratic
    corrected = sums%correction /= correction_none
    do k = pairs%start(i), pairs%start(i + 1) - 1
      j = pairs%neighbour(k)
      weight = volume(j)
      dv(1:dim) = p%v(1:dim, j) - p%v(1:dim, i)
      if (p%has_walls) then
        if (p%ptype(j) == type_virtual) then
          n = wall_pair_normal(p, i, j)
          dv(1:dim) = dot_product(dv(1:dim), n(1:dim)) * n(1:dim)
        end if
      end if
      dx(1:dim) = p%x(1:dim, j) - p%x(1:dim, i)
      ! grad_i W_ij = gradient_factor (x_i - x_j)
      gw(1:dim) = -pairs%gradient_factor(k) * dx(1:dim)
      if (continuity) divergence = divergence + continuity_weight(p, j) * dot_product(dv(1:dim), gw(1:dim))
      ! rings: the cell areas A_j = m_j / eta_j (not A_j r_j / r_i: axisymmetric)
      moment_r = moment_r + weight * dx(1) * gw(1)
      if (quadratic) &
        gw(1:dim) = quadratic_gradient(p%grad_correction(1:dim, 1:nb, i), dx(1:dim) / p%h(i), pairs%w(k), dim)
      call add_dyad(grad, weight, dv, gw, dim)
      if (corrected) call add_dyad(moment, weight, dx, gw, dim)
    end do
    sums%grad = grad
    sums%moment = moment
    sums%divergence = divergence
    sums%moment_r = moment_r
  end subroutine add_gradient_pairs

  !> Particle i's mirror images (mirror_walls) into its sums.
  pure subroutine add_image_gradient(i, wall_pairs, volume, p, sums)
    integer, intent(in) :: i
    type(wall_pairs_t), intent(in) :: wall_pairs
    real(dp), intent(in) :: volume(:)
    type(particles_t), intent(in) :: p
    type(gradient_sums_t), intent(inout) :: sums
    real(dp) :: dv(3), dx(3), gw(3), n(3)
    integer :: j, k, dim, nb

    dim = p%dim
    nb = basis_size(dim)
    dv = 0.0_dp
    dx = 0.0_dp
    gw = 0.0_dp
    do k = wall_pairs%start(i), wall_pairs%start(i + 1) - 1
      j = wall_pairs%neighbour(k)
      associate (wall => wall_pairs%maps(wall_pairs%wall(k)))
        dv(1:dim) = mirror_vector(wall, p%v(1:dim, j), dim) - p%v(1:dim, i)
        dx(1:dim) = x_image(wall, p%x(1:dim, j), dim) - p%x(1:dim, i)
        if (p%has_walls) then
          if (p%ptype(j) == type_virtual) then
            n = 0.0_dp
            n(1:dim) = mirror_vector(wall, p%wall_normal(1:dim, j), dim)
            dv(1:dim) = dot_product(dv(1:dim), n(1:dim)) * n(1:dim)
          end if
        end if
      end associate
      gw(1:dim) = wall_pairs%dwdx(1:dim, k)
      if (sums%continuity) &
        sums%divergence = sums%divergence + continuity_weight(p, j) * dot_product(dv(1:dim), gw(1:dim))
      sums%moment_r = sums%moment_r + volume(j) * dx(1) * gw(1)
      if (sums%quadratic) &
        gw(1:dim) = quadratic_gradient(p%grad_correction(1:dim, 1:nb, i), dx(1:dim) / p%h(i), wall_pairs%w(k), dim)
      call add_dyad(sums%grad, volume(j), dv, gw, dim)
      if (sums%correction /= correction_none) call add_dyad(sums%moment, volume(j), dx, gw, dim)
    end do
  end subroutine add_image_gradient

  !> Particle i's velocity gradient and density rate from its sums: the linear correction, the
  !> rings' hoop rate.
  pure subroutine finish_gradient(i, sums, p)
    integer, intent(in) :: i
    type(gradient_sums_t), intent(inout) :: sums
    type(particles_t), intent(inout) :: p
    real(dp) :: inverse(3, 3)
    logical :: invertible
    integer :: dim

    dim = p%dim
    if (sums%correction /= correction_none .and. .not. sums%quadratic) then
      call invert(sums%moment, dim, inverse, invertible)
      if (invertible) then
        sums%grad(1:dim, 1:dim) = matmul(sums%grad(1:dim, 1:dim), inverse(1:dim, 1:dim))
        p%grad_correction(1:3, 1:3, i) = inverse
        p%correction_order(i) = correction_linear
      end if
    end if
    ! a ring: the hoop strain rate k u_r / r (thesis Eq. 19 with the first moment k of the
    ! planar sums, 1 where they are corrected; axisymmetric), no rotation about the axis
    if (p%axisymmetric) then
      p%hoop_factor(i) = sums%moment_r
      if (sums%correction /= correction_none) then
        if (p%correction_order(i) /= correction_none) p%hoop_factor(i) = 1.0_dp
      end if
      sums%grad(3, 3) = p%hoop_factor(i) * p%v(1, i) / p%x(1, i)
    end if
    p%grad_v(:, :, i) = sums%grad
    if (sums%continuity) then
      ! rings: d eta/dt = eta (d rho/dt / rho + u_r / r), the hoop rate as in grad(3, 3)
      if (p%axisymmetric) sums%divergence = p%rho(i) * (sums%divergence - (1.0_dp - p%hoop_factor(i)) * p%v(1, i) / &
        p%x(1, i))
      p%drho(i) = -sums%divergence
    end if
  end subroutine finish_gradient

  !> The pair sums of velocity_gradient for Cartesian particles without gradient correction or
  !> wall particles: L_i += m_j / rho_j (v_j - v_i) grad_i W_ij and, with `continuity`, the
  !> divergence sum m_j (v_j - v_i) . grad_i W_ij, without the general loop's per-pair tests.
  pure subroutine add_plain_gradient(i, pairs, continuity, p, volume, grad, divergence)
    integer, intent(in) :: i
    type(pair_list_t), intent(in) :: pairs
    logical, intent(in) :: continuity
    type(particles_t), intent(in) :: p
    real(dp), intent(in) :: volume(:)   !< m_j / rho_j
    real(dp), intent(inout) :: grad(3, 3), divergence
    integer :: j, k, dim, a, b
    real(dp) :: dv(3), gw(3), weight, sum_divergence

    dim = p%dim
    dv = 0.0_dp
    gw = 0.0_dp
    sum_divergence = 0.0_dp
    do k = pairs%start(i), pairs%start(i + 1) - 1
      j = pairs%neighbour(k)
      weight = volume(j)
      dv(1:dim) = p%v(1:dim, j) - p%v(1:dim, i)
      ! grad_i W_ij = gradient_factor (x_i - x_j)
      gw(1:dim) = pairs%gradient_factor(k) * (p%x(1:dim, i) - p%x(1:dim, j))
      sum_divergence = sum_divergence + p%mass(j) * (dv(1) * gw(1) + dv(2) * gw(2) + dv(3) * gw(3))
      do b = 1, 3
        do a = 1, 3
          grad(a, b) = grad(a, b) + weight * dv(a) * gw(b)
        end do
      end do
    end do
    if (continuity) divergence = divergence + sum_divergence
  end subroutine add_plain_gradient

  !> The corrected kernel gradient g_ij of particle i towards a neighbour at offset d = x_j - x_i,
  !> from the matrices velocity_gradient kept; gw = grad_i W_ij, w = W_ij.
  pure function corrected_gradient(p, i, d, w, gw, dim) result(g)
    type(particles_t), intent(in) :: p
    integer, intent(in) :: i, dim
    real(dp), intent(in) :: d(dim), w, gw(dim)
    real(dp) :: g(dim)

    select case (p%correction_order(i))
    case (correction_quadratic)
      g = quadratic_gradient(p%grad_correction(1:dim, 1:basis_size(dim), i), d / p%h(i), w, dim)
    case (correction_linear)
      g = matmul(gw, p%grad_correction(1:dim, 1:dim, i))
    case default
      g = gw
    end select
  end function corrected_gradient

  !> force^a = bracket^ab g^b, with the bracket symmetric (xx, yy, zz, xy, yz, zx). (Here, not
  !> in linalg: called once a pair, it is inlined only within its own module.)
  pure function tensor_times(bracket, g, dim) result(force)
    real(dp), intent(in) :: bracket(6)
    integer, intent(in) :: dim
    real(dp), intent(in) :: g(dim)
    real(dp) :: force(dim)

    select case (dim)
    case (1)
      force(1) = bracket(1) * g(1)
    case (2)
      force(1) = bracket(1) * g(1) + bracket(4) * g(2)
      force(2) = bracket(4) * g(1) + bracket(2) * g(2)
    case default
      force(1) = bracket(1) * g(1) + bracket(4) * g(2) + bracket(6) * g(3)
      force(2) = bracket(4) * g(1) + bracket(2) * g(2) + bracket(5) * g(3)
      force(3) = bracket(6) * g(1) + bracket(5) * g(2) + bracket(3) * g(3)
    end select
  end function tensor_times


  !> t^ab += weight u^a g^b (once a pair, so kept where it is inlined).
  pure subroutine add_dyad(t, weight, u, g, dim)
    real(dp), intent(inout) :: t(3, 3)
    real(dp), intent(in) :: weight, u(3), g(3)
    integer, intent(in) :: dim
    integer :: a, b

    do b = 1, dim
      do a = 1, dim
        t(a, b) = t(a, b) + weight * u(a) * g(b)
      end do
    end do
  end subroutine add_dyad


  !> Artificial stress R_i (Monaghan 2000; Gray et al. 2001): in the principal frame of the
  !> total stress, R^a'a' = -epsilon sigma^a'a' / rho^2 where sigma^a'a' > 0 (tension), else 0,
  !> rotated back. In 2D only the in-plane principal directions are used.
  subroutine compute_artificial_stress(p, epsilon)
    type(particles_t), intent(inout) :: p
    real(dp), intent(in) :: epsilon
    integer :: i, k
    real(dp) :: sigma(3, 3), values(3), axes(3, 3), r(3, 3), theta, c, s, rotated(3)

    !$omp parallel do default(none) shared(p, epsilon) private(i, k, sigma, values, axes, r, theta, c, s, &
    !$omp rotated) schedule(static) if(p%n >= parallel_pairs)
    do i = 1, p%n
      sigma = to_matrix(p%stress(:, i))
      do k = 1, 3
        sigma(k, k) = sigma(k, k) - p%p(i)
      end do
      if (p%dim == 2) then
        ! tan 2 theta = 2 sigma_xy / (sigma_xx - sigma_yy)
        theta = 0.5_dp * atan2(2.0_dp * sigma(1, 2), sigma(1, 1) - sigma(2, 2))
        c = cos(theta)
        s = sin(theta)
        rotated(1) = c * c * sigma(1, 1) + 2.0_dp * c * s * sigma(1, 2) + s * s * sigma(2, 2)
        rotated(2) = s * s * sigma(1, 1) - 2.0_dp * c * s * sigma(1, 2) + c * c * sigma(2, 2)
        rotated(1:2) = -epsilon * max(rotated(1:2), 0.0_dp) / p%rho(i)**2
        p%artificial(:, i) = 0.0_dp
        p%artificial(1, i) = c * c * rotated(1) + s * s * rotated(2)
        p%artificial(2, i) = s * s * rotated(1) + c * c * rotated(2)
        p%artificial(4, i) = c * s * (rotated(1) - rotated(2))
      else
        call principal_axes(sigma, values, axes)
        values = -epsilon * max(values, 0.0_dp) / p%rho(i)**2
        r = matmul(axes, matmul(reshape([values(1), 0.0_dp, 0.0_dp, 0.0_dp, values(2), 0.0_dp, &
          0.0_dp, 0.0_dp, values(3)], [3, 3]), transpose(axes)))
        p%artificial(:, i) = [r(1, 1), r(2, 2), r(3, 3), r(1, 2), r(2, 3), r(3, 1)]
      end if
    end do
    !$omp end parallel do
  end subroutine compute_artificial_stress

  !> dx_i/dt = v_i + epsilon sum_j m_j / rho_ij (v_j - v_i) W_ij  (Monaghan 1989).
  subroutine xsph_velocity(pairs, epsilon, p)
    type(pair_list_t), intent(in) :: pairs
    real(dp), intent(in) :: epsilon
    type(particles_t), intent(inout) :: p
    integer :: i, j, k, dim
    real(dp) :: correction(3)

    dim = p%dim
    !$omp parallel do default(none) shared(pairs, epsilon, p, dim) private(i, j, k, correction) &
    !$omp schedule(static) if(p%n >= parallel_pairs)
    do i = 1, p%n
      correction = 0.0_dp
      do k = pairs%start(i), pairs%start(i + 1) - 1
        j = pairs%neighbour(k)
        if (p%ptype(j) == type_virtual .or. p%ptype(i) == type_virtual) cycle
        correction(1:dim) = correction(1:dim) + p%mass(j) / (0.5_dp * (p%rho(i) + p%rho(j))) * &
          (p%v_half(1:dim, j) - p%v_half(1:dim, i)) * pairs%w(k)
      end do
      p%x_dot(1:dim, i) = p%v_half(1:dim, i) + epsilon * correction(1:dim)
    end do
    !$omp end parallel do
  end subroutine xsph_velocity

end module forces
