!> Symmetric 3x3 tensors stored as 6-vectors (xx, yy, zz, xy, yz, zx), and the operations the
!> material models need: the Jaumann rate, the deviator, J2, and principal axes.
module stress_tensor
  use kinds, only: dp
  implicit none
  private
  public :: to_matrix, to_voigt, jaumann_rate, second_invariant, von_mises_stress, principal_axes

contains

  pure function to_matrix(s) result(m)
    real(dp), intent(in) :: s(6)
    real(dp) :: m(3, 3)

    m(1, 1) = s(1); m(2, 2) = s(2); m(3, 3) = s(3)
    m(1, 2) = s(4); m(2, 1) = s(4)
    m(2, 3) = s(5); m(3, 2) = s(5)
    m(3, 1) = s(6); m(1, 3) = s(6)
  end function to_matrix

  pure function to_voigt(m) result(s)
    real(dp), intent(in) :: m(3, 3)
    real(dp) :: s(6)

    s = [m(1, 1), m(2, 2), m(3, 3), 0.5_dp * (m(1, 2) + m(2, 1)), 0.5_dp * (m(2, 3) + m(3, 2)), &
         0.5_dp * (m(3, 1) + m(1, 3))]
  end function to_voigt

  !> Jaumann rate of the deviatoric stress (thesis Eq. 7; Libersky & Petschek 1991):
  !>   ds/dt = 2 G (eps_dot - tr(eps_dot)/3 I) + s Omega^T + Omega s,
  !> with eps_dot = (L + L^T)/2 and Omega = (L - L^T)/2 from the velocity gradient
  !> L_ab = dv_a/dx_b.
  pure function jaumann_rate(shear_modulus, s, velocity_gradient) result(rate)
    real(dp), intent(in) :: shear_modulus, s(6), velocity_gradient(3, 3)
    real(dp) :: rate(6)
    real(dp) :: strain_rate(3, 3), spin(3, 3), sm(3, 3), r(3, 3), trace
    integer :: a

    strain_rate = 0.5_dp * (velocity_gradient + transpose(velocity_gradient))
    spin = 0.5_dp * (velocity_gradient - transpose(velocity_gradient))
    trace = strain_rate(1, 1) + strain_rate(2, 2) + strain_rate(3, 3)
    sm = to_matrix(s)
    r = 2.0_dp * shear_modulus * strain_rate + matmul(sm, transpose(spin)) + matmul(spin, sm)
    do a = 1, 3
      r(a, a) = r(a, a) - 2.0_dp * shear_modulus * trace / 3.0_dp
    end do
    rate = to_voigt(r)
  end function jaumann_rate

  !> J2 = s:s / 2 of a deviatoric tensor.
  pure real(dp) function second_invariant(s) result(j2)
    real(dp), intent(in) :: s(6)
    j2 = 0.5_dp * (s(1)**2 + s(2)**2 + s(3)**2) + s(4)**2 + s(5)**2 + s(6)**2
  end function second_invariant

  pure real(dp) function von_mises_stress(s) result(vm)
    real(dp), intent(in) :: s(6)
    vm = sqrt(3.0_dp * second_invariant(s))
  end function von_mises_stress

  !> Principal values and axes of a symmetric tensor (cyclic Jacobi rotations):
  !> m = axes diag(values) axes^T.
  pure subroutine principal_axes(m, values, axes)
    real(dp), intent(in) :: m(3, 3)
    real(dp), intent(out) :: values(3), axes(3, 3)
    real(dp) :: a(3, 3), theta, t, c, s, off, scale
    integer :: sweep, p, q, k
    real(dp) :: akp, akq, vkp, vkq

    a = m
    axes = 0.0_dp
    axes(1, 1) = 1.0_dp; axes(2, 2) = 1.0_dp; axes(3, 3) = 1.0_dp
    scale = max(maxval(abs(m)), tiny(1.0_dp))
    do sweep = 1, 50
      off = abs(a(1, 2)) + abs(a(1, 3)) + abs(a(2, 3))
      if (off <= 1.0e-15_dp * scale) exit
      do p = 1, 2
        do q = p + 1, 3
          if (abs(a(p, q)) <= 1.0e-300_dp) cycle
          theta = (a(q, q) - a(p, p)) / (2.0_dp * a(p, q))
          t = sign(1.0_dp, theta) / (abs(theta) + sqrt(theta * theta + 1.0_dp))
          c = 1.0_dp / sqrt(t * t + 1.0_dp)
          s = t * c
          do k = 1, 3
            akp = a(k, p); akq = a(k, q)
            a(k, p) = c * akp - s * akq
            a(k, q) = s * akp + c * akq
          end do
          do k = 1, 3
            akp = a(p, k); akq = a(q, k)
            a(p, k) = c * akp - s * akq
            a(q, k) = s * akp + c * akq
          end do
          do k = 1, 3
            vkp = axes(k, p); vkq = axes(k, q)
            axes(k, p) = c * vkp - s * vkq
            axes(k, q) = s * vkp + c * vkq
          end do
        end do
      end do
    end do
    values = [a(1, 1), a(2, 2), a(3, 3)]
  end subroutine principal_axes

end module stress_tensor
