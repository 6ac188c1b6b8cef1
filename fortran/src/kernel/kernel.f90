!> Smoothing kernels W(r, h) and their radial derivatives dW/dr.
!>
!> - Cubic B-spline (Monaghan & Lattanzio 1985; thesis Eq. 7), support 2h, normalisation
!>   1/h, 15/(7 pi h^2), 3/(2 pi h^3) in 1, 2, 3 D.
!> - Quintic spline (Morris 1996), support 3h, normalisation 1/(120 h), 7/(478 pi h^2),
!>   1/(120 pi h^3). The 3D constant follows from int W dV = 1 (int_0^3 f(q) q^2 dq = 30); the
!>   3/(359 pi h^3) printed in Liu & Liu (2003) integrates to 1.0028. The derivative is taken
!>   term by term here; the Liu & Liu code's quintic gradient is wrong for q <= 1.
!> - Wendland C2 (Wendland 1995; Dehnen & Aly 2012 scaling to support 2h):
!>   1D: 5/(8h) (1 - q/2)^3 (1.5 q + 1); 2D/3D: sigma (1 - q/2)^4 (2 q + 1) with
!>   sigma = 7/(4 pi h^2), 21/(16 pi h^3).
module kernel
  use kinds, only: dp
  implicit none
  private
  public :: kernel_support, kernel_w, kernel_w_dwdr, pair_kernel_values, pair_kernel_row, pair_gradient_row
  public :: kernel_cubic_spline, kernel_quintic_spline, kernel_wendland_c2

  integer, parameter :: kernel_cubic_spline = 1, kernel_quintic_spline = 2, kernel_wendland_c2 = 3

  real(dp), parameter :: pi = 3.14159265358979323846_dp

contains

  !> Support radius in units of h (kappa: W = 0 for r >= kappa h).
  pure real(dp) function kernel_support(kernel_id) result(kappa)
    integer, intent(in) :: kernel_id

    select case (kernel_id)
    case (kernel_quintic_spline)
      kappa = 3.0_dp
    case default
      kappa = 2.0_dp
    end select
  end function kernel_support

  !> Kernel value only.
  pure real(dp) function kernel_w(kernel_id, dim, r, h) result(w)
    integer, intent(in) :: kernel_id, dim
    real(dp), intent(in) :: r, h
    real(dp) :: dwdr

    call kernel_w_dwdr(kernel_id, dim, r, h, w, dwdr)
  end function kernel_w

  !> Kernel value and dW/dr at distance r >= 0.
  pure subroutine kernel_w_dwdr(kernel_id, dim, r, h, w, dwdr)
    integer, intent(in) :: kernel_id, dim
    real(dp), intent(in) :: r, h
    real(dp), intent(out) :: w, dwdr

    select case (kernel_id)
    case (kernel_quintic_spline)
      call quintic_spline(dim, r / h, h, w, dwdr)
    case (kernel_wendland_c2)
      call wendland_c2(dim, r / h, h, w, dwdr)
    case default
      call cubic_spline(dim, r / h, h, w, dwdr)
    end select
  end subroutine kernel_w_dwdr

  !> What the pair list stores for a pair at distance r: W and (dW/dr)/r (0 for coincident
  !> particles, which exert no kernel force). Every search uses this, so all give the same values.
  pure subroutine pair_kernel_values(kernel_id, dim, r, h, w, gradient_factor)
    integer, intent(in) :: kernel_id, dim
    real(dp), intent(in) :: r, h
    real(dp), intent(out) :: w, gradient_factor
    real(dp) :: dwdr

    call kernel_w_dwdr(kernel_id, dim, r, h, w, dwdr)
    if (r > 0.0_dp) then
      gradient_factor = dwdr / r
    else
      gradient_factor = 0.0_dp
    end if
  end subroutine pair_kernel_values

  !> Kernel values of a row of pairs, in place: on entry w holds r_ij^2 and gradient_factor
  !> holds h_ij; on exit they hold W(r_ij, h_ij) and (dW/dr)/r (0 for coincident particles).
  !> The pair lists of every step pass through here, so the cubic spline has a branch-free
  !> loop with one division a pair: (dW/dr)/r = sigma/h^2 (-2 + 3q/2) for q < 1 and
  !> -sigma/h^2 (2 - q)^2 / (2q) for 1 <= q < 2 (Monaghan & Lattanzio 1985, as cubic_spline).
  pure subroutine pair_kernel_row(kernel_id, dim, w, gradient_factor)
    integer, intent(in) :: kernel_id, dim
    real(dp), contiguous, intent(inout) :: w(:), gradient_factor(:)
    real(dp) :: norm, r2, inv_h, q, t, sigma, value, slope, inv_h2
    integer :: k

    select case (kernel_id)
    case (kernel_cubic_spline)
      norm = cubic_norm(dim)
      do k = 1, size(w)
        r2 = w(k)
        inv_h = 1.0_dp / gradient_factor(k)
        q = sqrt(r2) * inv_h
        t = 2.0_dp - q
        inv_h2 = inv_h * inv_h
        sigma = norm * merge(inv_h2 * inv_h, merge(inv_h2, inv_h, dim == 2), dim == 3)
        value = merge(2.0_dp / 3.0_dp - q * q + 0.5_dp * q * q * q, merge(t * t * t / 6.0_dp, 0.0_dp, q < 2.0_dp), &
          q < 1.0_dp)
        slope = merge(-2.0_dp + 1.5_dp * q, merge(-0.5_dp * t * t / max(q, 1.0_dp), 0.0_dp, q < 2.0_dp), q < 1.0_dp)
        w(k) = sigma * value
        gradient_factor(k) = merge(sigma * inv_h2 * slope, 0.0_dp, r2 > 0.0_dp)
      end do
    case default
      do k = 1, size(w)
        r2 = w(k)
        call pair_kernel_values(kernel_id, dim, sqrt(r2), gradient_factor(k), w(k), slope)
        gradient_factor(k) = slope
      end do
    end select
  end subroutine pair_kernel_row

  !> The cubic spline's normalisation times h^dim: 1, 15/(7 pi), 3/(2 pi) in 1, 2, 3 D.
  pure real(dp) function cubic_norm(dim) result(norm)
    integer, intent(in) :: dim

    select case (dim)
    case (1)
      norm = 1.0_dp
    case (2)
      norm = 15.0_dp / (7.0_dp * pi)
    case default
      norm = 3.0_dp / (2.0_dp * pi)
    end select
  end function cubic_norm

  !> The gradient factors of pair_kernel_row alone, for pair lists whose W no sum reads (a
  !> Taylor bar: continuity density, no artificial stress): on entry gradient_factor holds h_ij,
  !> on exit (dW/dr)/r at the squared distances r2, the same numbers pair_kernel_row gives.
  pure subroutine pair_gradient_row(kernel_id, dim, r2, gradient_factor)
    integer, intent(in) :: kernel_id, dim
    real(dp), contiguous, intent(in) :: r2(:)
    real(dp), contiguous, intent(inout) :: gradient_factor(:)
    real(dp) :: norm, inv_h, q, t, sigma, slope, inv_h2, w
    integer :: k

    select case (kernel_id)
    case (kernel_cubic_spline)
      norm = cubic_norm(dim)
      do k = 1, size(r2)
        inv_h = 1.0_dp / gradient_factor(k)
        q = sqrt(r2(k)) * inv_h
        t = 2.0_dp - q
        inv_h2 = inv_h * inv_h
        sigma = norm * merge(inv_h2 * inv_h, merge(inv_h2, inv_h, dim == 2), dim == 3)
        slope = merge(-2.0_dp + 1.5_dp * q, merge(-0.5_dp * t * t / max(q, 1.0_dp), 0.0_dp, q < 2.0_dp), q < 1.0_dp)
        gradient_factor(k) = merge(sigma * inv_h2 * slope, 0.0_dp, r2(k) > 0.0_dp)
      end do
    case default
      do k = 1, size(r2)
        call pair_kernel_values(kernel_id, dim, sqrt(r2(k)), gradient_factor(k), w, slope)
        gradient_factor(k) = slope
      end do
    end select
  end subroutine pair_gradient_row

  pure subroutine cubic_spline(dim, q, h, w, dwdr)
    integer, intent(in) :: dim
    real(dp), intent(in) :: q, h
    real(dp), intent(out) :: w, dwdr
    real(dp) :: sigma

    select case (dim)
    case (1)
      sigma = 1.0_dp / h
    case (2)
      sigma = 15.0_dp / (7.0_dp * pi * h * h)
    case default
      sigma = 3.0_dp / (2.0_dp * pi * h * h * h)
    end select
    if (q < 1.0_dp) then
      w = sigma * (2.0_dp / 3.0_dp - q * q + 0.5_dp * q * q * q)
      dwdr = sigma / h * (-2.0_dp * q + 1.5_dp * q * q)
    else if (q < 2.0_dp) then
      w = sigma * (2.0_dp - q)**3 / 6.0_dp
      dwdr = -sigma / h * 0.5_dp * (2.0_dp - q)**2
    else
      w = 0.0_dp
      dwdr = 0.0_dp
    end if
  end subroutine cubic_spline

  pure subroutine quintic_spline(dim, q, h, w, dwdr)
    integer, intent(in) :: dim
    real(dp), intent(in) :: q, h
    real(dp), intent(out) :: w, dwdr
    real(dp) :: sigma, t1, t2, t3

    select case (dim)
    case (1)
      sigma = 1.0_dp / (120.0_dp * h)
    case (2)
      sigma = 7.0_dp / (478.0_dp * pi * h * h)
    case default
      sigma = 1.0_dp / (120.0_dp * pi * h * h * h)
    end select
    t1 = max(3.0_dp - q, 0.0_dp)
    t2 = max(2.0_dp - q, 0.0_dp)
    t3 = max(1.0_dp - q, 0.0_dp)
    ! W = sigma [ (3-q)^5 - 6 (2-q)^5 + 15 (1-q)^5 ], each term present inside its own range.
    w = sigma * (t1**5 - 6.0_dp * t2**5 + 15.0_dp * t3**5)
    dwdr = sigma / h * (-5.0_dp * t1**4 + 30.0_dp * t2**4 - 75.0_dp * t3**4)
  end subroutine quintic_spline

  pure subroutine wendland_c2(dim, q, h, w, dwdr)
    integer, intent(in) :: dim
    real(dp), intent(in) :: q, h
    real(dp), intent(out) :: w, dwdr
    real(dp) :: sigma, s

    s = max(1.0_dp - 0.5_dp * q, 0.0_dp)
    select case (dim)
    case (1)
      sigma = 5.0_dp / (8.0_dp * h)
      w = sigma * s**3 * (1.5_dp * q + 1.0_dp)
      dwdr = -3.0_dp * sigma / h * q * s * s
    case (2)
      sigma = 7.0_dp / (4.0_dp * pi * h * h)
      w = sigma * s**4 * (2.0_dp * q + 1.0_dp)
      dwdr = -5.0_dp * sigma / h * q * s**3
    case default
      sigma = 21.0_dp / (16.0_dp * pi * h * h * h)
      w = sigma * s**4 * (2.0_dp * q + 1.0_dp)
      dwdr = -5.0_dp * sigma / h * q * s**3
    end select
  end subroutine wendland_c2

end module kernel
