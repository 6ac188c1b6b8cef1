!> Total-Lagrangian SPH for elastic solids (Bonet & Kulasegaram 2000; Vidal, Bonet & Huerta
!> 2007; Ganzenmueller 2015). Every sum runs over the neighbours of the reference (initial)
!> configuration, with kernel gradients taken there and corrected so that the deformation
!> gradient is exact for any linear deformation:
!>   F_i = sum_j V_j (x_j - x_i) (x) G_ij,
!> with G_ij the corrected gradient weight of the reference configuration: linear, G_ij = B_i
!> grad W_ij(X), B_i = M_i^-T, M_i = sum_j V_j (X_j - X_i) (x) grad W_ij(X) (exact for linear
!> fields), or quadratic (gradient_correction = 'quadratic': the kernel-weighted least squares of
!> forces.f90, exact for quadratic fields, such as the displacement of a bent plate, also at a
!> free surface). St. Venant-Kirchhoff stress S = lambda tr(E) I + 2 mu E, E = (F^T F - I) / 2,
!> P = F S, and
!>   dv_i/dt = 1/rho0_i sum_j V_j (P_i G_ij - P_j G_ji) - sum_j m_j Pi_ij grad W_ij(X),
!> the derivative of the strain energy sum V_i psi(F_i) with Monaghan's viscosity Pi_ij: pair
!> forces are antisymmetric, so momentum is conserved. The specific internal energy takes the
!> stress power P_i : dF_i/dt / rho0_i (and the viscous heating), so kinetic plus internal energy
!> is conserved up to the time integration. The kernel never moves with the
!> particles, so the tensile instability of the updated form does not arise and no
!> artificial stress is needed; the neighbours are those of the start (no search after it).
!> In 2D (plane strain) F_33 = 1.
module total_lagrangian
  use kinds, only: dp
  use parallel_config, only: parallel_pairs, parallel_light
  use pair_list, only: pair_list_t
  use particles, only: particles_t
  use stress_tensor, only: to_voigt
  use viscosity, only: monaghan_viscosity
  use linalg, only: basis_size, quadratic_basis, quadratic_gradient, add_outer, invert_general, invert
  implicit none
  private
  public :: reference_state_t, reference_init, reference_rates

  !> The reference configuration and the per-step stress.
  type :: reference_state_t
    logical :: ready = .false.
    real(dp), allocatable :: volume(:)             !< V_j = m_j / rho0_j
    real(dp), allocatable :: rho0(:)
    integer, allocatable :: start(:), neighbour(:)  !< reference neighbour rows
    integer, allocatable :: reverse(:)             !< entry of (j, i) in row j, for entry (i, j)
    real(dp), allocatable :: kernel_gradient(:, :) !< grad_i W_ij(X) per entry (dim, entries)
    real(dp), allocatable :: gradient(:, :)        !< G_ij, corrected (dim, entries)
    real(dp), allocatable :: piola(:, :, :)        !< first Piola-Kirchhoff stress P_i (3, 3, n)
    real(dp), allocatable :: lambda(:), mu(:)      !< Lame constants of each particle's material
  end type reference_state_t

contains

  !> Take the current positions as the reference: neighbours from `pairs` (searched at these
  !> positions, with kernel values), kernel gradients, corrected weights.
  subroutine reference_init(ref, p, pairs, lambda, mu, quadratic)
    type(reference_state_t), intent(out) :: ref
    type(particles_t), intent(in) :: p
    type(pair_list_t), intent(in) :: pairs
    real(dp), intent(in) :: lambda(:), mu(:)   !< Lame constants of each particle's material
    logical, intent(in) :: quadratic           !< quadratic least-squares weights, else linear
    integer :: i, j, k, dim, n, nb, back
    real(dp) :: moment(3, 3), b(3, 3), fit(9, 9), d(3), inverse(3, 3)
    logical :: invertible, invertible_m

    n = p%n
    dim = p%dim
    nb = basis_size(dim)
    ref%lambda = lambda
    ref%mu = mu
    ref%volume = p%mass / p%rho
    ref%rho0 = p%rho
    ref%start = pairs%start(1:n + 1)
    ref%neighbour = pairs%neighbour(1:pairs%n_entries)
    allocate (ref%kernel_gradient(dim, pairs%n_entries), ref%gradient(dim, pairs%n_entries), &
      ref%reverse(pairs%n_entries), ref%piola(3, 3, n))
    !$omp parallel do default(none) shared(ref, p, pairs, n, dim, nb, quadratic) private(i, j, k, moment, b, fit, d, &
    !$omp invertible, invertible_m, inverse, back) schedule(static) if(n >= parallel_pairs)
    do i = 1, n
      moment = 0.0_dp
      fit = 0.0_dp
      d = 0.0_dp
      do k = ref%start(i), ref%start(i + 1) - 1
        j = ref%neighbour(k)
        ! grad_i W_ij = gradient_factor (x_i - x_j) (pair_list)
        ref%kernel_gradient(1:dim, k) = pairs%gradient_factor(k) * (p%x(1:dim, i) - p%x(1:dim, j))
        d(1:dim) = p%x(1:dim, j) - p%x(1:dim, i)
        moment(1:dim, 1:dim) = moment(1:dim, 1:dim) + ref%volume(j) * &
          spread(d(1:dim), 2, dim) * spread(ref%kernel_gradient(1:dim, k), 1, dim)
        if (quadratic) call add_outer(fit, quadratic_basis(d(1:dim) / p%h(i), dim), ref%volume(j) * pairs%w(k), nb)
        do back = ref%start(j), ref%start(j + 1) - 1
          if (ref%neighbour(back) == i) exit
        end do
        ref%reverse(k) = back
      end do
      invertible = .false.
      if (quadratic) call invert_general(fit, nb, invertible)
      ! B_i = M_i^-T; the plain kernel gradient where M_i is singular (too few neighbours)
      call invert(moment, dim, inverse, invertible_m)
      b = identity()
      if (invertible_m) b(1:dim, 1:dim) = transpose(inverse(1:dim, 1:dim))
      do k = ref%start(i), ref%start(i + 1) - 1
        j = ref%neighbour(k)
        if (invertible) then
          d(1:dim) = (p%x(1:dim, j) - p%x(1:dim, i)) / p%h(i)
          ref%gradient(1:dim, k) = quadratic_gradient(fit(1:dim, 1:nb) / p%h(i), d(1:dim), pairs%w(k), dim)
        else
          ref%gradient(1:dim, k) = matmul(b(1:dim, 1:dim), ref%kernel_gradient(1:dim, k))
        end if
      end do
    end do
    !$omp end parallel do
    ref%ready = .true.
  end subroutine reference_init

  !> F, density rho0 / det F, wave speed, stress (Cauchy: p and the deviator in Voigt order, for
  !> output and the time step), accelerations and energy rates at the current positions.
  subroutine reference_rates(ref, alpha, beta, eta, gravity, p)
    type(reference_state_t), intent(inout) :: ref
    real(dp), intent(in) :: alpha, beta, eta, gravity(3)
    type(particles_t), intent(inout) :: p
    integer :: i, j, k, dim, n, a, b
    real(dp) :: f(3, 3), green(3, 3), second(3, 3), first(3, 3), cauchy(3, 3), jacobian, pressure
    real(dp) :: acc(3), de, x_ij(3), v_ij(3), vr, pi_ij, grad(3)

    n = p%n
    dim = p%dim
    !$omp parallel do default(none) shared(ref, p, n, dim) private(i, j, k, a, b, f, green, second, &
    !$omp first, cauchy, jacobian, pressure) schedule(static) if(n >= parallel_light)
    do i = 1, n
      f = 0.0_dp
      do k = ref%start(i), ref%start(i + 1) - 1
        j = ref%neighbour(k)
        do b = 1, dim
          do a = 1, dim
            f(a, b) = f(a, b) + ref%volume(j) * (p%x(a, j) - p%x(a, i)) * ref%gradient(b, k)
          end do
        end do
      end do
      if (dim < 3) f(dim + 1:3, dim + 1:3) = identity_block(3 - dim)
      green = 0.5_dp * (matmul(transpose(f), f) - identity())
      second = 2.0_dp * ref%mu(i) * green
      second(1, 1) = second(1, 1) + ref%lambda(i) * trace(green)
      second(2, 2) = second(2, 2) + ref%lambda(i) * trace(green)
      second(3, 3) = second(3, 3) + ref%lambda(i) * trace(green)
      first = matmul(f, second)
      ref%piola(:, :, i) = first
      jacobian = determinant(f)
      p%rho(i) = ref%rho0(i) / jacobian
      ! the elastic wave speed sqrt((K + 4 G / 3) / rho), for the viscosity and the time step
      p%c(i) = sqrt((ref%lambda(i) + 2.0_dp * ref%mu(i)) / p%rho(i))
      cauchy = matmul(first, transpose(f)) / jacobian
      pressure = -trace(cauchy) / 3.0_dp
      p%p(i) = pressure
      cauchy(1, 1) = cauchy(1, 1) + pressure
      cauchy(2, 2) = cauchy(2, 2) + pressure
      cauchy(3, 3) = cauchy(3, 3) + pressure
      p%stress(:, i) = to_voigt(cauchy)
    end do
    !$omp end parallel do
    p%stress_rate = 0.0_dp
    p%drho = 0.0_dp

    !$omp parallel do default(none) shared(ref, p, n, dim, alpha, beta, eta, gravity) private(i, j, k, a, b, acc, de, &
    !$omp x_ij, v_ij, vr, pi_ij, grad) schedule(static) if(n >= parallel_pairs)
    do i = 1, n
      acc = 0.0_dp
      de = 0.0_dp
      x_ij = 0.0_dp
      v_ij = 0.0_dp
      grad = 0.0_dp
      do k = ref%start(i), ref%start(i + 1) - 1
        j = ref%neighbour(k)
        v_ij(1:dim) = p%v(1:dim, i) - p%v(1:dim, j)
        do b = 1, dim
          do a = 1, dim
            acc(a) = acc(a) + ref%volume(j) / ref%rho0(i) * (ref%piola(a, b, i) * ref%gradient(b, k) - &
              ref%piola(a, b, j) * ref%gradient(b, ref%reverse(k)))
            ! the stress power P_i : dF_i/dt / rho0_i, dF_i/dt = sum_j V_j (v_j - v_i) (x) G_ij
            de = de - ref%volume(j) / ref%rho0(i) * ref%piola(a, b, i) * v_ij(a) * ref%gradient(b, k)
          end do
        end do
        grad(1:dim) = ref%kernel_gradient(1:dim, k)
        ! Monaghan's viscosity on approaching pairs (current positions and velocities)
        x_ij(1:dim) = p%x(1:dim, i) - p%x(1:dim, j)
        vr = dot_product(v_ij(1:dim), x_ij(1:dim))
        if (vr < 0.0_dp) then
          pi_ij = monaghan_viscosity(vr, dot_product(x_ij(1:dim), x_ij(1:dim)), 0.5_dp * (p%h(i) + p%h(j)), &
            0.5_dp * (p%c(i) + p%c(j)), 0.5_dp * (p%rho(i) + p%rho(j)), alpha, beta, eta**2)
          acc(1:dim) = acc(1:dim) - p%mass(j) * pi_ij * grad(1:dim)
          de = de + 0.5_dp * p%mass(j) * pi_ij * dot_product(v_ij(1:dim), grad(1:dim))
        end if
      end do
      p%a(1:dim, i) = gravity(1:dim) + acc(1:dim)
      p%de(i) = de
    end do
    !$omp end parallel do
  end subroutine reference_rates

  pure function identity() result(m)
    real(dp) :: m(3, 3)

    m = identity_block(3)
  end function identity

  pure function identity_block(size_) result(m)
    integer, intent(in) :: size_
    real(dp) :: m(size_, size_)
    integer :: a

    m = 0.0_dp
    do a = 1, size_
      m(a, a) = 1.0_dp
    end do
  end function identity_block

  pure real(dp) function trace(m)
    real(dp), intent(in) :: m(3, 3)

    trace = m(1, 1) + m(2, 2) + m(3, 3)
  end function trace

  pure real(dp) function determinant(m)
    real(dp), intent(in) :: m(3, 3)

    determinant = m(1, 1) * (m(2, 2) * m(3, 3) - m(2, 3) * m(3, 2)) - m(1, 2) * (m(2, 1) * m(3, 3) - m(2, 3) * m(3, 1)) &
      + m(1, 3) * (m(2, 1) * m(3, 2) - m(2, 2) * m(3, 1))
  end function determinant

end module total_lagrangian
