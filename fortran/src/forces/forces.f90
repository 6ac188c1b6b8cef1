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
  use linalg, only: basis_size, quadratic_basis, quadratic_gradient, add_outer, invert_general, invert
  implicit none
  private
  public :: momentum_and_energy, xsph_velocity, velocity_gradient, compute_artificial_stress, plain_pairs, &
    limited_midpoint_approach, reconstructed_viscosity
  public :: monaghan_viscosity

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
    real(dp), allocatable :: a(:, :), w_ref(:), volume(:)
    integer :: i, j, k, dim
    real(dp) :: acc(3), de, v_j(3), a_j(6), r_j(6), bracket(6), f_n, grad(3), acc_pair(3), n_j(3), push
    real(dp) :: contact(9), wall_acc(3), part_i(6), part_j(6), grad_j(3), d_ij(3), image(3), hoop_q, wall_q
    real(dp) :: grad_v(3, 3), divergence
    logical :: use_artificial, corrected, plain, fuse

    dim = p%dim
    allocate (a(6, p%n))
    call stress_over_rho2(p, a)
    use_artificial = p%artificial_stress
    corrected = p%corrected
    ! Cartesian particles, no correction, no wall particles: add_plain_pairs
    plain = plain_pairs(p) .and. .not. reconstructed_viscosity(sph, p)
    ! (velocity_gradient uses its own pair loop wherever this one is not plain)
    fuse = gradient_sums .and. plain .and. p%strength
    if (fuse) then
      allocate (volume(p%n))
      call particle_volumes(p, volume)
    else
      allocate (volume(0))
    end if
    allocate (w_ref(p%n))
    if (use_artificial) then
      do i = 1, p%n
        w_ref(i) = kernel_w(kernel_id, dim, p%spacing(i), p%h(i))
      end do
    end if
    v_j = 0.0_dp
    r_j = 0.0_dp
    !$omp parallel do default(none) shared(pairs, wall_pairs, sph, p, a, w_ref, dim, use_artificial, gravity, &
    !$omp corrected, plain, fuse, volume) private(i, j, k, acc, de, v_j, a_j, r_j, bracket, f_n, grad, &
    !$omp acc_pair, n_j, push, contact, wall_acc, part_i, part_j, grad_j, d_ij, image, hoop_q, wall_q, grad_v, &
    !$omp divergence) &
    !$omp schedule(static) if(p%n >= parallel_pairs)
    do i = 1, p%n
      acc = 0.0_dp
      de = 0.0_dp
      contact = 0.0_dp
      wall_acc = 0.0_dp
      hoop_q = 0.0_dp
      wall_q = 0.0_dp
      if (p%has_walls) then
        if (p%ptype(i) == type_virtual) then
          p%a(:, i) = 0.0_dp
          p%de(i) = 0.0_dp
          cycle
        end if
      end if
      if (plain) then
        grad_v = 0.0_dp
        divergence = 0.0_dp
        call add_plain_pairs(i, pairs, a, w_ref, use_artificial, sph, p, fuse, volume, acc, de, grad_v, divergence)
        if (fuse) then
          p%grad_v(:, :, i) = grad_v
          p%drho(i) = -divergence
        end if
      else
      do k = pairs%start(i), pairs%start(i + 1) - 1
        j = pairs%neighbour(k)
        if (p%axisymmetric) then
          ! rings: (r_j sigma_i + r_i sigma_j) / (eta_i eta_j) (add_hoop_terms)
          part_i = a(:, i) * (p%rho(i) / p%rho(j)) * p%x(1, j)
          part_j = a(:, j) * (p%rho(j) / p%rho(i)) * p%x(1, i)
        else
          part_i = a(:, i)
          part_j = a(:, j)
        end if
        if (use_artificial) then
          f_n = stress_factor(pairs%w(k) * 2.0_dp / (w_ref(i) + w_ref(j)), sph%artificial_stress_exponent)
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
        if (corrected) then
          ! Each particle's stress acts through its own corrected gradient (Bonet & Lok 1999):
          ! dv_i/dt = sum_j m_j (a_i g_ij - a_j g_ji), the transpose of the corrected velocity
          ! gradient; the pair force stays antisymmetric, so momentum and energy are conserved.
          d_ij(1:dim) = p%x(1:dim, j) - p%x(1:dim, i)
          grad_j(1:dim) = -corrected_gradient(p, j, -d_ij(1:dim), pairs%w(k), -grad(1:dim), dim)
          grad(1:dim) = corrected_gradient(p, i, d_ij(1:dim), pairs%w(k), grad(1:dim), dim)
        end if
        if (p%has_walls) then
          if (p%ptype(j) == type_virtual) then
            ! the wall moves relative to i only along its normal (free slip; friction comes
            ! later), and its stress is the mirror image of the material's (wall_particles)
            n_j = wall_pair_normal(p, i, j)
            v_j(1:dim) = p%v(1:dim, i) + dot_product(p%v(1:dim, j) - p%v(1:dim, i), n_j(1:dim)) * n_j(1:dim)
            acc_pair = 0.0_dp
            call drop_shear(bracket, n_j)
            call add_pair(i, j, v_j(1:dim), bracket, grad(1:dim), p, sph, dim, acc_pair, de, hoop_q=wall_q)
            push = dot_product(acc_pair(1:dim), n_j(1:dim))
            wall_acc(1:dim) = wall_acc(1:dim) + wall_part(acc_pair, push, n_j, p%wall_friction(j), dim)
            call add_contact(push, n_j, p%wall_friction(j), p%v(:, j), dim, contact)
            cycle
          end if
        end if
        if (corrected) then
          call add_pair(i, j, p%v(1:dim, j), part_i, grad(1:dim), p, sph, dim, acc, de, part_j, grad_j(1:dim), &
            hoop_q=hoop_q)
        else
          call add_pair(i, j, p%v(1:dim, j), bracket, grad(1:dim), p, sph, dim, acc, de, hoop_q=hoop_q)
        end if
      end do
      end if
      do k = wall_pairs%start(i), wall_pairs%start(i + 1) - 1
        j = wall_pairs%neighbour(k)
        grad(1:dim) = wall_pairs%dwdx(1:dim, k)
        image(1:dim) = x_image(wall_pairs%maps(wall_pairs%wall(k)), p%x(1:dim, j), dim)
        ! an image's own correction matrix is close to i's next to the plane: i's is used for both
        if (corrected) grad(1:dim) = corrected_gradient(p, i, image(1:dim) - p%x(1:dim, i), wall_pairs%w(k), &
          grad(1:dim), dim)
        associate (wall => wall_pairs%maps(wall_pairs%wall(k)))
          v_j(1:dim) = mirror_vector(wall, p%v(1:dim, j), dim)
          a_j = mirror_tensor(wall, a(:, j))
          if (p%axisymmetric) then
            ! the image's radius is signed: across the axis r sigma continues as an odd function
            bracket = a(:, i) * (p%rho(i) / p%rho(j)) * image(1) + a_j * (p%rho(j) / p%rho(i)) * p%x(1, i)
          else
            bracket = a(:, i) + a_j
          end if
          if (use_artificial) then
            r_j = mirror_tensor(wall, p%artificial(:, j))
            f_n = stress_factor(wall_pairs%w(k) * 2.0_dp / (w_ref(i) + w_ref(j)), sph%artificial_stress_exponent)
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
              v_j(1:dim) = p%v(1:dim, i) + dot_product(v_j(1:dim) - p%v(1:dim, i), n_j(1:dim)) * n_j(1:dim)
              acc_pair = 0.0_dp
              call drop_shear(bracket, n_j)
              call add_pair(i, j, v_j(1:dim), bracket, grad(1:dim), p, sph, dim, acc_pair, de, &
                image_of_x=image(1:dim), hoop_q=wall_q)
              push = dot_product(acc_pair(1:dim), n_j(1:dim))
              wall_acc(1:dim) = wall_acc(1:dim) + wall_part(acc_pair, push, n_j, p%wall_friction(j), dim)
              call add_contact(push, n_j, p%wall_friction(j), mirror_vector(wall, p%v(1:dim, j), dim), dim, &
                contact)
              cycle
            end if
          end if
          if (p%axisymmetric) then
            if (image(1) < 0.0_dp) then
              acc_pair(1:dim) = p%mass(j) * tensor_times(bracket, grad(1:dim), dim)
              de = de - 0.5_dp * dot_product(p%v(1:dim, i) + v_j(1:dim), acc_pair(1:dim))
            end if
          end if
          call add_pair(i, j, v_j(1:dim), bracket, grad(1:dim), p, sph, dim, acc, de, &
            image_of_x=image(1:dim), hoop_q=hoop_q)
        end associate
      end do
      ! A wall only pushes: if on balance its pairs would pull the particle, it lets go.
      if (contact(1) > 0.0_dp) then
        acc(1:dim) = acc(1:dim) + wall_acc(1:dim)
        hoop_q = hoop_q + wall_q
      end if
      if (p%axisymmetric) call add_hoop_terms(i, p, acc, de, contact, hoop_q)
      p%a(1:dim, i) = acc(1:dim) + gravity(1:dim)
      p%de(i) = de
      if (p%has_walls) call finish_contacts(i, dim, contact, p)
    end do
    !$omp end parallel do

  end subroutine momentum_and_energy

  !> The pair sums of momentum_and_energy for Cartesian particles without gradient correction
  !> or wall particles, the common case (the Taylor bar spends most of its time here): the same
  !> terms as the general loop with add_pair, without its per-pair tests for rings, corrections
  !> and wall particles. (A branch-free artificial viscosity, min(vr, 0), measured 4 % slower.)
  !> With `with_gradient`, also the pair sums of add_plain_gradient, term for term in the same
  !> order (dv = v_j - v_i = -v_ij exactly): L_i += m_j/rho_j dv (x) grad_i W_ij and the
  !> divergence sum m_j dv . grad_i W_ij.
  pure subroutine add_plain_pairs(i, pairs, a, w_ref, use_artificial, sph, p, with_gradient, volume, acc, de, &
      grad_v, divergence)
    integer, intent(in) :: i
    type(pair_list_t), intent(in) :: pairs
    real(dp), intent(in) :: a(:, :), w_ref(:)
    logical, intent(in) :: use_artificial, with_gradient
    type(sph_settings_t), intent(in) :: sph
    type(particles_t), intent(in) :: p
    real(dp), intent(in) :: volume(:)   !< m_j / rho_j, used with `with_gradient`
    real(dp), intent(inout) :: acc(3), de, grad_v(3, 3), divergence
    integer :: j, k, dim, c, b
    real(dp) :: bracket(6), x_ij(3), v_ij(3), grad(3), force(3), vr, pi_ij, f_n, eta2, weight

    dim = p%dim
    eta2 = sph%eta**2
    x_ij = 0.0_dp
    v_ij = 0.0_dp
    grad = 0.0_dp
    do k = pairs%start(i), pairs%start(i + 1) - 1
      j = pairs%neighbour(k)
      bracket = a(:, i) + a(:, j)
      if (use_artificial) then
        f_n = stress_factor(pairs%w(k) * 2.0_dp / (w_ref(i) + w_ref(j)), sph%artificial_stress_exponent)
        bracket = bracket + f_n * (p%artificial(:, i) + p%artificial(:, j))
      end if
      x_ij(1:dim) = p%x(1:dim, i) - p%x(1:dim, j)
      v_ij(1:dim) = p%v(1:dim, i) - p%v(1:dim, j)
      grad = pairs%gradient_factor(k) * x_ij
      if (with_gradient) then
        weight = volume(j)
        divergence = divergence - p%mass(j) * (v_ij(1) * grad(1) + v_ij(2) * grad(2) + v_ij(3) * grad(3))
        do b = 1, 3
          do c = 1, 3
            grad_v(c, b) = grad_v(c, b) - weight * v_ij(c) * grad(b)
          end do
        end do
      end if
      ! Monaghan's artificial viscosity on approaching pairs (as add_pair)
      vr = v_ij(1) * x_ij(1) + v_ij(2) * x_ij(2) + v_ij(3) * x_ij(3)
      if (vr < 0.0_dp) then
        pi_ij = monaghan_viscosity(vr, x_ij(1)**2 + x_ij(2)**2 + x_ij(3)**2, 0.5_dp * (p%h(i) + p%h(j)), &
          0.5_dp * (p%c(i) + p%c(j)), 0.5_dp * (p%rho(i) + p%rho(j)), sph%alpha, sph%beta, eta2)
        bracket(1:3) = bracket(1:3) - pi_ij
      end if
      force(1) = bracket(1) * grad(1) + bracket(4) * grad(2) + bracket(6) * grad(3)
      force(2) = bracket(4) * grad(1) + bracket(2) * grad(2) + bracket(5) * grad(3)
      force(3) = bracket(6) * grad(1) + bracket(5) * grad(2) + bracket(3) * grad(3)
      acc = acc + p%mass(j) * force
      de = de - 0.5_dp * p%mass(j) * (v_ij(1) * force(1) + v_ij(2) * force(2) + v_ij(3) * force(3))
    end do
  end subroutine add_plain_pairs

  !> Monaghan's artificial viscosity of an approaching pair (vr = v_ij . x_ij < 0):
  !> Pi_ij = (-alpha c_ij mu + beta mu^2) / rho_ij, mu = h_ij vr / d, d = r^2 + eta^2 h_ij^2, taken
  !> as t (beta t - alpha c_ij d) / (d^2 rho_ij), t = h_ij vr, with one division (c_ij, rho_ij:
  !> the pair's means; eta2 = eta^2).
  pure real(dp) function monaghan_viscosity(vr, r2, h_ij, c_ij, rho_ij, alpha, beta, eta2) result(pi_ij)
    real(dp), intent(in) :: vr, r2, h_ij, c_ij, rho_ij, alpha, beta, eta2
    real(dp) :: d, t

    d = r2 + eta2 * h_ij * h_ij
    t = h_ij * vr
    pi_ij = t * (beta * t - alpha * c_ij * d) / (d * d * rho_ij)
  end function monaghan_viscosity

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

  !> Free slip on a wall plane of normal n: remove the shear part of the pair bracket on that
  !> plane, B <- B - (tau n^T + n tau^T) with tau = B n - (n.B.n) n, so the wall carries no shear
  !> traction; the normal stresses along the wall still complete the kernel support.
  pure subroutine drop_shear(bracket, normal)
    real(dp), intent(inout) :: bracket(6)
    real(dp), intent(in) :: normal(3)
    real(dp) :: b(3, 3), n(3), tau(3)
    integer :: a, c

    n = normal
    b = reshape([bracket(1), bracket(4), bracket(6), bracket(4), bracket(2), bracket(5), bracket(6), &
      bracket(5), bracket(3)], [3, 3])
    tau = matmul(b, n)
    tau = tau - dot_product(n, tau) * n
    do c = 1, 3
      do a = 1, 3
        b(a, c) = b(a, c) - tau(a) * n(c) - n(a) * tau(c)
      end do
    end do
    bracket = [b(1, 1), b(2, 2), b(3, 3), b(1, 2), b(2, 3), b(3, 1)]
  end subroutine drop_shear

  !> Axisymmetric rings (r, z): rho holds eta = 2 pi r rho, A_j = m_j / eta_j is a ring's cell
  !> area and V_i = 2 pi r_i A_i its volume. The momentum equation is
  !>   dv_i/dt = 2 pi sum_j m_j (r_j sigma_i + r_i sigma_j) / (eta_i eta_j) grad_i W_ij
  !>             - 2 pi k_i sigma_thth,i / eta_i e_r
  !> (images j' at their signed radius r_j'; k_i = p%hoop_factor, the radial first moment
  !> sum_j A_j (r_j - r_i) dW_ij/dr_i of the planar sums, 1 with a gradient correction), the
  !> continuum (1 / (rho r)) [div_rz(r sigma) - sigma_thth e_r] = div sigma / rho. The particle
  !> pair force is antisymmetric and the energy rate books its work (half to each) and the hoop
  !> work 2 pi k sigma_thth u_r / eta, so kinetic plus booked internal energy are conserved by
  !> the particle sums. Across the axis the signed radius (exact for uniform states) is not
  !> antisymmetric: the pairs (i, j') and (j, i') push alike instead of oppositely, so
  !> momentum_and_energy books the whole work of such a pair's stress force into i's energy
  !> rate. A uniform isotropic stress gives sum_j A_j (r_i + r_j) grad W - k e_r
  !> = 2 r_i sum_j A_j grad W: no force wherever the planar lattice sum vanishes, also next to
  !> the axis.
  !> The strain rate (velocity_gradient) is the planar SPH gradient with the cell areas,
  !> D_i = sum_j A_j (v_j - v_i) (x) grad_i W_ij, plus the hoop rate k_i u_r,i / r_i. The exact
  !> adjoint of the pair bracket above would be the weights A_j r_j / r_i, but those are
  !> negative for the axis images (-1 for a ring's own image, -3 for the next one's): with them
  !> the axis column of a static column in a cylinder (tests/test_axisymmetric.py) rang
  !> radially at ~1 m/s, its rings at +-30 kPa against 2 kPa of weight. With A_j the stress
  !> power sum_i V_i sigma_i : D_i differs from the pair work by
  !> 2 pi A_i A_j (r_j - r_i) (sigma_i - sigma_j) : (v_i - v_j) (x) grad_i W_ij per pair, a
  !> product of three neighbour differences (nil for uniform stress or rigid motion).
  !> Why r_j sigma_i + r_i sigma_j and not r_i sigma_i + r_j sigma_j (the adjoint of the
  !> weights A_j): the radial force of the latter is
  !> [sum_j A_j r_j sigma_j dW/dr - k sigma_i] / (rho r_i) + ..., a ring's own hoop stress against
  !> its neighbours' stresses, so a stress difference between neighbours pushes with 1 / r. In the
  !> lab silo (Krieg, tension cut-off) a ring at the axis whose pressure is cut to zero during
  !> the settling rebound was pushed at k p / (rho r) ~ 200 m/s2 and the axis column went unstable
  !> (rings at p = 0, 14 kPa elsewhere, the discharge stalled). Here the 1 / r part is the ring's
  !> own k (sigma_rr - sigma_thth) / (rho r), the deviatoric hoop term of the earlier form
  !> 2 pi r_i (planar sum of (sigma_i + sigma_j)) + (s_rr - s_thth) / r, whose pair force was
  !> not antisymmetric (its power residual pi m_i m_j (r_i - r_j) (v_i + v_j) . B_ij grad W,
  !> linear in the velocity itself, fed the energy growth of the axisymmetric Taylor bar).
  !> The artificial viscosity (add_pair) is planar, weighted by the pair's mean radius. Its
  !> radial part from (r_j - r_i) / 2, 2 pi q_i = 2 pi sum_j m_j Pi_ij (r_j - r_i) / (r_i + r_j)
  !> dW_ij/dr_i, pulls rings toward the axis under a uniform Pi (about Pi k / (2 rho r)); the
  !> viscous hoop stress viscous_q takes it back, but only as far as ring i's own hoop
  !> compression accounts for each pair's radial approach (hoop_share) and only while it
  !> resists the radial motion (q_i u_r,i < 0), its work -2 pi q_i u_r,i > 0 booked in de: it
  !> can only dissipate, and a uniform compression gets no viscous force.
  !> Stress storage (xx, yy, zz, ...) is (rr, zz, thth, ...).
  pure subroutine add_hoop_terms(i, p, acc, de, contact, viscous_q)
    integer, intent(in) :: i
    type(particles_t), intent(in) :: p
    real(dp), intent(inout) :: acc(3), de, contact(9)
    real(dp), intent(in) :: viscous_q
    real(dp), parameter :: two_pi = 2.0_dp * acos(-1.0_dp)
    real(dp) :: sigma_thth

    acc(1:2) = two_pi * acc(1:2)
    de = two_pi * de
    contact(1) = two_pi * contact(1)
    sigma_thth = -p%p(i)
    if (p%strength) sigma_thth = sigma_thth + p%stress(3, i)
    acc(1) = acc(1) - two_pi * p%hoop_factor(i) * sigma_thth / p%rho(i)
    de = de + two_pi * p%hoop_factor(i) * sigma_thth * p%v(1, i) / p%rho(i)
    ! the artificial viscosity's hoop stress (add_pair), only while it resists the radial
    ! motion, so that its work (in de) is dissipated
    if (viscous_q * p%v(1, i) < 0.0_dp) then
      acc(1) = acc(1) + two_pi * viscous_q
      de = de - two_pi * viscous_q * p%v(1, i)
    end if
  end subroutine add_hoop_terms


  !> One neighbour's contribution to particle i's acceleration and energy rate. The neighbour is
  !> particle j, or its mirror image (then v_j and x are the image's).
  !> With `bracket_j` and `grad_j` (the corrected form), `bracket` is i's part acting through
  !> `grad` and `bracket_j` j's part through `grad_j`; the viscous term is split between them.
  pure subroutine add_pair(i, j, v_j, bracket, grad, p, sph, dim, acc, de, bracket_j, grad_j, image_of_x, hoop_q)
    integer, intent(in) :: i, j, dim
    real(dp), intent(in) :: v_j(dim), grad(dim)
    real(dp), intent(inout) :: bracket(6)
    type(particles_t), intent(in) :: p
    type(sph_settings_t), intent(in) :: sph
    real(dp), intent(inout) :: acc(3), de
    real(dp), intent(in), optional :: bracket_j(6), grad_j(dim)
    real(dp), intent(in), optional :: image_of_x(dim)
    real(dp), intent(inout), optional :: hoop_q
    real(dp) :: x_ij(3), v_ij(3), vr, h_ij, mu, pi_ij, force(3), other(6), g_r

    if (present(image_of_x)) then
      x_ij(1:dim) = p%x(1:dim, i) - image_of_x
    else
      x_ij(1:dim) = p%x(1:dim, i) - p%x(1:dim, j)
    end if
    v_ij(1:dim) = p%v(1:dim, i) - v_j
    vr = dot_product(v_ij(1:dim), x_ij(1:dim))
    ! with the reconstruction only the approach left after it counts, and only where the pair
    ! also approaches (vr < 0): the viscous work stays dissipative
    if (vr < 0.0_dp .and. reconstructed_viscosity(sph, p)) &
      vr = min(0.0_dp, reconstructed_approach(i, j, v_ij(1:dim), x_ij(1:dim), p, dim, present(image_of_x)))
    if (vr < 0.0_dp) then
      h_ij = 0.5_dp * (p%h(i) + p%h(j))
      mu = h_ij * vr / (dot_product(x_ij(1:dim), x_ij(1:dim)) + sph%eta**2 * h_ij * h_ij)
      if (p%axisymmetric) then
        ! rho holds eta = 2 pi r rho: scale as the stress bracket, rho_ij / (eta_i eta_j), with
        ! the pair's mean radius (r_i + r_j) / 2 (an image's unsigned): the pair force is
        ! antisymmetric and its work, all of it in de, never positive. hoop_q collects the
        ! radial part of (r_j - r_i) / 2 for the viscous hoop stress (add_hoop_terms), scaled
        ! by hoop_share: unscaled, it turned the shear-driven approach of pairs into a hoop
        ! stress resisting every convergence on the axis, and the lab silo's discharge stalled
        ! (0.057 kg out by 1 s against 0.28 kg without it).
        pi_ij = (-sph%alpha * 0.5_dp * (p%c(i) + p%c(j)) * mu + sph%beta * mu * mu) * &
          0.5_dp * (true_density(p, i) + true_density(p, j)) / (p%rho(i) * p%rho(j)) * &
          0.5_dp * (p%x(1, i) + p%x(1, j))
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
    else
      pi_ij = 0.0_dp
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

  !> Whether the artificial viscosity acts on the reconstructed pair velocities (solids: the
  !> velocity gradients of this step are there before the momentum sweep).
  pure logical function reconstructed_viscosity(sph, p)
    type(sph_settings_t), intent(in) :: sph
    type(particles_t), intent(in) :: p

    reconstructed_viscosity = sph%viscosity_reconstruction .and. p%strength .and. p%strength
  end function reconstructed_viscosity

  !> The pair's approach (v_i* - v_j*) . x_ij after each velocity is carried to the pair's
  !> midpoint along its own velocity gradient (limited_midpoint_approach). Mirror images (walls
  !> and the axis) are not reconstructed: across the axis a ring falling free toward it (no
  !> neighbours, no stress) is stopped by its own image's viscosity alone, and the
  !> reconstruction there, with i's gradient for the image's, left it nothing to resist. Wall
  !> particles carry no gradient (phi = 0).
  pure real(dp) function reconstructed_approach(i, j, v_ij, x_ij, p, dim, image) result(approach)
    integer, intent(in) :: i, j, dim
    real(dp), intent(in) :: v_ij(dim), x_ij(dim)
    type(particles_t), intent(in) :: p
    logical, intent(in) :: image

    if (image) then
      approach = dot_product(v_ij, x_ij)
    else
      approach = limited_midpoint_approach(v_ij, x_ij, p%grad_v(:, :, i), p%grad_v(:, :, j), dim)
    end if
  end function reconstructed_approach

  !> (v_i* - v_j*) . x_ij with v_i* = v_i - phi L_i x_ij / 2 and v_j* = v_j + phi L_j x_ij / 2,
  !> x_ij = x_i - x_j, L(a, b) = dv_a/dx_b; phi is van Leer's limiter in the form
  !> max(0, min(1, 4 r / (1 + r)^2)) of the ratio r of the two slopes x_ij . L x_ij along the pair
  !> (after Frontiere, Raskin & Owen 2017, J. Comput. Phys. 332, 160, and Rosswog 2020, MNRAS 498,
  !> 4230). In a linear velocity field (equal slopes, phi = 1) nothing is left, so a steady shear
  !> flow sees no viscosity; on noise at the particle scale the slopes disagree, phi -> 0 and the
  !> whole difference counts. The gradients are 3 x 3 (grad_v's layout), their first dim rows and
  !> columns used.
  pure real(dp) function limited_midpoint_approach(v_ij, x_ij, grad_i, grad_j, dim) result(approach)
    integer, intent(in) :: dim
    real(dp), intent(in) :: v_ij(dim), x_ij(dim), grad_i(3, 3), grad_j(3, 3)
    ! fixed-size locals: automatic (dim) arrays are heap-allocated by gfortran, per pair
    real(dp) :: slope_i(3), slope_j(3), along_i, along_j, ratio, phi
    integer :: a

    if (dim == 2) then
      ! written out: the general loops over dim cost more than the arithmetic in 2D and
      ! axisymmetric runs, where this is a quarter of the step
      slope_i(1) = grad_i(1, 1) * x_ij(1) + grad_i(1, 2) * x_ij(2)
      slope_i(2) = grad_i(2, 1) * x_ij(1) + grad_i(2, 2) * x_ij(2)
      slope_j(1) = grad_j(1, 1) * x_ij(1) + grad_j(1, 2) * x_ij(2)
      slope_j(2) = grad_j(2, 1) * x_ij(1) + grad_j(2, 2) * x_ij(2)
      along_i = x_ij(1) * slope_i(1) + x_ij(2) * slope_i(2)
      along_j = x_ij(1) * slope_j(1) + x_ij(2) * slope_j(2)
    else
      do a = 1, dim
        slope_i(a) = dot_product(grad_i(a, 1:dim), x_ij)
        slope_j(a) = dot_product(grad_j(a, 1:dim), x_ij)
      end do
      along_i = dot_product(x_ij, slope_i(1:dim))
      along_j = dot_product(x_ij, slope_j(1:dim))
    end if
    phi = 0.0_dp
    if (along_i * along_j > 0.0_dp) then
      ratio = along_i / along_j
      phi = min(1.0_dp, 4.0_dp * ratio / (1.0_dp + ratio)**2)
    end if
    approach = 0.0_dp
    do a = 1, dim
      approach = approach + (v_ij(a) - 0.5_dp * phi * (slope_i(a) + slope_j(a))) * x_ij(a)
    end do
  end function limited_midpoint_approach

  !> The share of a pair's radial approach rate that ring i's own hoop compression accounts for:
  !> min(1, (u_r,i / r_i) / (du_r / dr)) when both are negative, else 0.
  pure real(dp) function hoop_share(hoop_rate, du_r, dr) result(share)
    real(dp), intent(in) :: hoop_rate, du_r, dr

    share = 0.0_dp
    if (hoop_rate >= 0.0_dp .or. dr == 0.0_dp) return
    if (du_r / dr >= 0.0_dp) return
    share = min(1.0_dp, hoop_rate / (du_r / dr))
  end function hoop_share

  !> force^a = bracket^ab g^b, with the bracket symmetric (xx, yy, zz, xy, yz, zx).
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
    integer :: i, j, k, dim, nb
    real(dp) :: grad(3, 3), moment(3, 3), dv(3), dx(3), gw(3), weight, inverse(3, 3), n(3)
    real(dp) :: fit(9, 9), basis(9), divergence, moment_r
    real(dp), allocatable :: volume(:)
    logical :: invertible, quadratic_i, plain

    dim = p%dim
    nb = basis_size(dim)
    ! Cartesian particles, no correction, no wall particles: add_plain_gradient
    plain = plain_pairs(p) .and. correction == correction_none
    dv = 0.0_dp
    dx = 0.0_dp
    allocate (volume(p%n))
    ! (after the momentum sweep's pair sums only the mirror images need them)
    if (.not. (plain .and. pair_sums_done) .or. wall_pairs%n_entries > 0) call particle_volumes(p, volume)
    !$omp parallel do default(none) shared(pairs, wall_pairs, p, dim, correction, nb, continuity, plain, volume, &
    !$omp pair_sums_done) &
    !$omp private(i, j, k, grad, moment, dv, dx, gw, weight, inverse, invertible, n, fit, basis, quadratic_i, &
    !$omp divergence, moment_r) &
    !$omp schedule(static)
    do i = 1, p%n
      grad = 0.0_dp
      moment = 0.0_dp
      quadratic_i = .false.
      divergence = 0.0_dp
      moment_r = 0.0_dp
      if (correction /= correction_none) p%correction_order(i) = correction_none
      if (p%has_walls) then
        if (p%ptype(i) == type_virtual) then
          p%grad_v(:, :, i) = 0.0_dp
          if (continuity) p%drho(i) = 0.0_dp
          cycle
        end if
      end if
      if (correction == correction_quadratic) then
        ! the least-squares moments first: the gradient weights need their inverse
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
        call invert_general(fit, nb, invertible)
        if (invertible) then
          p%grad_correction(1:dim, 1:nb, i) = fit(1:dim, 1:nb) / p%h(i)
          p%correction_order(i) = correction_quadratic
          quadratic_i = .true.
        end if
      end if
      if (plain .and. pair_sums_done) then
        grad = p%grad_v(:, :, i)
        if (continuity) then
          divergence = -p%drho(i)
        else
          p%drho(i) = 0.0_dp     ! the momentum sweep's divergence is not a rate here
        end if
      else if (plain) then
        call add_plain_gradient(i, pairs, continuity, p, volume, grad, divergence)
      else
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
        ! rings: the cell areas A_j = m_j / eta_j (not A_j r_j / r_i: add_hoop_terms)
        moment_r = moment_r + weight * dx(1) * gw(1)
        if (quadratic_i) gw(1:dim) = &
          quadratic_gradient(p%grad_correction(1:dim, 1:nb, i), dx(1:dim) / p%h(i), pairs%w(k), dim)
        call add_dyad(grad, weight, dv, gw, dim)
        if (correction /= correction_none) call add_dyad(moment, weight, dx, gw, dim)
      end do
      end if
      do k = wall_pairs%start(i), wall_pairs%start(i + 1) - 1
        j = wall_pairs%neighbour(k)
        associate (wall => wall_pairs%maps(wall_pairs%wall(k)))
          weight = volume(j)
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
        if (continuity) divergence = divergence + continuity_weight(p, j) * dot_product(dv(1:dim), gw(1:dim))
        moment_r = moment_r + weight * dx(1) * gw(1)
        if (quadratic_i) gw(1:dim) = &
          quadratic_gradient(p%grad_correction(1:dim, 1:nb, i), dx(1:dim) / p%h(i), wall_pairs%w(k), dim)
        call add_dyad(grad, weight, dv, gw, dim)
        if (correction /= correction_none) call add_dyad(moment, weight, dx, gw, dim)
      end do
      if (correction /= correction_none .and. .not. quadratic_i) then
        call invert(moment, dim, inverse, invertible)
        if (invertible) then
          grad(1:dim, 1:dim) = matmul(grad(1:dim, 1:dim), inverse(1:dim, 1:dim))
          p%grad_correction(1:3, 1:3, i) = inverse
          p%correction_order(i) = correction_linear
        end if
      end if
      ! a ring: the hoop strain rate k u_r / r (thesis Eq. 19 with the first moment k of the
      ! planar sums, 1 where they are corrected; add_hoop_terms), no rotation about the axis
      if (p%axisymmetric) then
        p%hoop_factor(i) = moment_r
        if (correction /= correction_none) then
          if (p%correction_order(i) /= correction_none) p%hoop_factor(i) = 1.0_dp
        end if
        grad(3, 3) = p%hoop_factor(i) * p%v(1, i) / p%x(1, i)
      end if
      p%grad_v(:, :, i) = grad
      if (continuity) then
        ! rings: d eta/dt = eta (d rho/dt / rho + u_r / r), the hoop rate as in grad(3, 3)
        if (p%axisymmetric) divergence = p%rho(i) * (divergence - (1.0_dp - p%hoop_factor(i)) * p%v(1, i) / p%x(1, i))
        p%drho(i) = -divergence
      end if
    end do
    !$omp end parallel do
  end subroutine velocity_gradient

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

  !> t^ab += weight u^a g^b.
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
