!> Monaghan's artificial viscosity (Monaghan 1992) as the pair sums of the momentum equation use
!> it:
!>   Pi_ij = (-alpha c_ij mu_ij + beta mu_ij^2) / rho_ij when v_ij . x_ij < 0, else 0,
!>   mu_ij = h_ij v_ij . x_ij / (r_ij^2 + eta^2 h_ij^2)
!> (c_ij, rho_ij, h_ij: the pair's means), for particles and for axisymmetric rings, and the
!> optional reconstruction that lets it act only on what a linear velocity field does not
!> explain (limited_midpoint_approach).
module viscosity
  use kinds, only: dp
  use particles, only: particles_t
  use case_type, only: sph_settings_t
  implicit none
  private
  public :: monaghan_viscosity, reconstructed_viscosity, reconstructed_approach, limited_midpoint_approach

contains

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

  !> Whether the artificial viscosity acts on the reconstructed pair velocities (solids: the
  !> velocity gradients of this step are there before the momentum sweep).
  pure logical function reconstructed_viscosity(sph, p)
    type(sph_settings_t), intent(in) :: sph
    type(particles_t), intent(in) :: p

    reconstructed_viscosity = sph%viscosity_reconstruction .and. p%strength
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

end module viscosity
