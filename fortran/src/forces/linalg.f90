!> The small dense algebra of the kernel-gradient corrections and the total-Lagrangian form:
!> the quadratic polynomial basis and its least-squares gradient weights, moment matrices, and
!> the inverses of 3 x 3 and up to 9 x 9 matrices, and a symmetric tensor freed of its shear on
!> a plane.
module linalg
  use kinds, only: dp
  implicit none
  private
  public :: basis_size, quadratic_basis, quadratic_gradient, add_outer, invert_general, invert
  public :: drop_shear

contains

  !> Terms of the quadratic polynomial basis: the dim linear ones, then the quadratic ones.
  pure integer function basis_size(dim)
    integer, intent(in) :: dim
    basis_size = dim + dim * (dim + 1) / 2
  end function basis_size

  !> P(d) = (d, d_1^2/2, ..., d_1 d_2, ...) for an offset d already divided by h_i.
  pure function quadratic_basis(d, dim) result(basis)
    integer, intent(in) :: dim
    real(dp), intent(in) :: d(dim)
    real(dp) :: basis(basis_size(dim))

    select case (dim)
    case (1)
      basis = [d(1), 0.5_dp * d(1)**2]
    case (2)
      basis = [d(1), d(2), 0.5_dp * d(1)**2, d(1) * d(2), 0.5_dp * d(2)**2]
    case default
      basis = [d(1), d(2), d(3), 0.5_dp * d(1)**2, 0.5_dp * d(2)**2, 0.5_dp * d(3)**2, d(1) * d(2), &
        d(2) * d(3), d(3) * d(1)]
    end select
  end function quadratic_basis

  !> g = B P(d) W: the quadratic least-squares gradient weight of one neighbour (B already
  !> carries the 1/h_i of the scaled offsets).
  pure function quadratic_gradient(b, d, w, dim) result(g)
    integer, intent(in) :: dim
    real(dp), intent(in) :: b(:, :), d(dim), w
    real(dp) :: g(dim)

    g = matmul(b, quadratic_basis(d, dim)) * w
  end function quadratic_gradient

  !> m += weight P P^T (the least-squares moment matrix).
  pure subroutine add_outer(m, basis, weight, nb)
    real(dp), intent(inout) :: m(9, 9)
    integer, intent(in) :: nb
    real(dp), intent(in) :: basis(nb), weight
    integer :: a, c

    do c = 1, nb
      do a = 1, nb
        m(a, c) = m(a, c) + weight * basis(a) * basis(c)
      end do
    end do
  end subroutine add_outer

  !> In-place inverse of the leading n x n block by Gauss-Jordan elimination with partial
  !> pivoting; not invertible when a pivot falls below 1e-10 of the largest diagonal entry.
  pure subroutine invert_general(m, n, invertible)
    real(dp), intent(inout) :: m(9, 9)
    integer, intent(in) :: n
    logical, intent(out) :: invertible
    real(dp) :: a(9, 18), row(18), tolerance, factor
    integer :: col, r, pivot

    a = 0.0_dp
    a(1:n, 1:n) = m(1:n, 1:n)
    do r = 1, n
      a(r, n + r) = 1.0_dp
    end do
    tolerance = 1.0e-10_dp * maxval([(abs(m(r, r)), r = 1, n)])
    invertible = tolerance > 0.0_dp
    if (.not. invertible) return
    do col = 1, n
      pivot = col - 1 + maxloc(abs(a(col:n, col)), dim=1)
      if (abs(a(pivot, col)) <= tolerance) then
        invertible = .false.
        return
      end if
      if (pivot /= col) then
        row(1:2 * n) = a(col, 1:2 * n)
        a(col, 1:2 * n) = a(pivot, 1:2 * n)
        a(pivot, 1:2 * n) = row(1:2 * n)
      end if
      a(col, 1:2 * n) = a(col, 1:2 * n) / a(col, col)
      do r = 1, n
        if (r == col) cycle
        factor = a(r, col)
        if (factor /= 0.0_dp) a(r, 1:2 * n) = a(r, 1:2 * n) - factor * a(col, 1:2 * n)
      end do
    end do
    m(1:n, 1:n) = a(1:n, n + 1:2 * n)
  end subroutine invert_general

  !> Inverse of the leading dim x dim block; not invertible when nearly singular (a particle
  !> with too few neighbours keeps its uncorrected gradient).
  pure subroutine invert(m, dim, inverse, invertible)
    real(dp), intent(in) :: m(3, 3)
    integer, intent(in) :: dim
    real(dp), intent(out) :: inverse(3, 3)
    logical, intent(out) :: invertible
    real(dp) :: det, scale

    inverse = 0.0_dp
    scale = maxval(abs(m(1:dim, 1:dim)))**dim
    select case (dim)
    case (1)
      det = m(1, 1)
      invertible = abs(det) > 1.0e-3_dp * scale
      if (invertible) inverse(1, 1) = 1.0_dp / det
    case (2)
      det = m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1)
      invertible = abs(det) > 1.0e-3_dp * scale
      if (invertible) inverse(1:2, 1:2) = reshape([m(2, 2), -m(2, 1), -m(1, 2), m(1, 1)], [2, 2]) / det
    case default
      det = m(1, 1) * (m(2, 2) * m(3, 3) - m(2, 3) * m(3, 2)) - m(1, 2) * (m(2, 1) * m(3, 3) - m(2, 3) * m(3, 1)) &
        + m(1, 3) * (m(2, 1) * m(3, 2) - m(2, 2) * m(3, 1))
      invertible = abs(det) > 1.0e-3_dp * scale
      if (invertible) then
        inverse(1, 1) = m(2, 2) * m(3, 3) - m(2, 3) * m(3, 2)
        inverse(1, 2) = m(1, 3) * m(3, 2) - m(1, 2) * m(3, 3)
        inverse(1, 3) = m(1, 2) * m(2, 3) - m(1, 3) * m(2, 2)
        inverse(2, 1) = m(2, 3) * m(3, 1) - m(2, 1) * m(3, 3)
        inverse(2, 2) = m(1, 1) * m(3, 3) - m(1, 3) * m(3, 1)
        inverse(2, 3) = m(1, 3) * m(2, 1) - m(1, 1) * m(2, 3)
        inverse(3, 1) = m(2, 1) * m(3, 2) - m(2, 2) * m(3, 1)
        inverse(3, 2) = m(1, 2) * m(3, 1) - m(1, 1) * m(3, 2)
        inverse(3, 3) = m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1)
        inverse = inverse / det
      end if
    end select
  end subroutine invert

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


end module linalg
