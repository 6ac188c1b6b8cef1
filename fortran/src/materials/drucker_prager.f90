!> Drucker-Prager elastic-plastic solid for granular materials, as a pure point update.
!> Yield function, tension positive (Bui, Fukagawa, Sako & Ohno 2008, IJNAMG 32:1537, Eq. 20):
!>   f = sqrt(J2) + alpha I1 - k,  I1 = tr(sigma) = -3 p,
!> so with the pressure p positive in compression f = sqrt(J2) - 3 alpha p - k. Plane-strain
!> constants from the friction angle phi and cohesion c (Bui et al. 2008, Eq. 21):
!>   alpha = tan(phi) / sqrt(9 + 12 tan^2 phi),  k = 3 c / sqrt(9 + 12 tan^2 phi),
!> and alpha_psi from the dilatancy angle psi by the same law (plastic potential
!> g = sqrt(J2) + alpha_psi I1; psi = 0 gives no plastic volume change).
!>
!> Pressure from the logarithmic volumetric strain eps_v (compression positive, integrated from
!> -tr of the velocity gradient) less its plastic part: p = K (eps_v - eps_v^p).
!> Return mapping of the elastic trial state (closed form for this cone):
!> - past the apex (3 alpha p + k < 0, the material would carry tension it cannot): tension
!>   cracking, the normal stresses are moved back to the apex p = -k / (3 alpha) and the
!>   deviator, which the apex cannot carry, is zeroed (Bui et al. 2008, Sect. 3.3). The crack
!>   opening is not plastic volume (eps_v^p is unchanged): the crack closes without stress and
!>   the pressure returns only once eps_v is back where the material cracked, as the tension
!>   cut-off of the Krieg (LS-DYNA soil-and-foam) pressure. Booked as plastic volume, powder
!>   that had loosened while falling (eps_v down to -0.8) and recompacted on landing carried
!>   K (eps_v - eps_v^p) = 62 kPa while still looser than it started (a block dropped into the
!>   die, 0.4 kPa of weight: its particles were thrown out at up to 8 m/s; tests/test_powder_walls.py);
!> - outside the cone: d_lambda = f / (G + 9 alpha alpha_psi K); sqrt(J2) is reduced by
!>   G d_lambda (the deviator scaled radially) and p raised by 3 K alpha_psi d_lambda. With
!>   psi = 0 this is exactly Bui's stress scaling s <- s (3 alpha p + k) / sqrt(J2).
!> eps_v^p takes up the change of p; the equivalent plastic strain grows by d_lambda / sqrt(3).
module drucker_prager
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use stress_tensor, only: second_invariant
  use group_reader, only: group_reader_t, check_parameters_for, given, entry_line, where
  use material_traits, only: material_traits_t
  implicit none
  private
  public :: plane_strain_constants, drucker_prager_return, drucker_prager_settings_t, read_drucker_prager, &
    drucker_prager_update, drucker_prager_traits, drucker_prager_parameters

  !> f = sqrt(J2) + alpha I1 - k; alpha_psi of the plastic potential
  type :: drucker_prager_settings_t
    real(dp) :: alpha = 0.0_dp, k = 0.0_dp, alpha_psi = 0.0_dp
    logical :: tension_cracking = .false.     !< past the apex, back to the apex
  end type drucker_prager_settings_t

  type(material_traits_t), parameter :: drucker_prager_traits = material_traits_t(name='drucker_prager', &
    strength=.true., volumetric=.true., granular=.true., n_history=1, plastic=.true.)

  !> The parameters of the model besides the elastic constants and the granular separation.
  character(len=24), parameter :: drucker_prager_parameters(6) = [character(len=24) :: 'friction_angle', &
    'cohesion', 'dilatancy_angle', 'dp_alpha', 'dp_k', 'tension_cracking']

contains

  !> alpha and k directly, or from friction angle and cohesion (plane-strain fit, Bui et al. 2008).
  subroutine read_drucker_prager(context, settings, error)
    type(group_reader_t), intent(inout) :: context
    type(drucker_prager_settings_t), intent(out) :: settings
    type(error_t), allocatable, intent(out) :: error
    real(dp), parameter :: degree = acos(-1.0_dp) / 180.0_dp
    real(dp) :: angle, cohesion, ignored

    if (given(context, 'dp_alpha') .or. given(context, 'dp_k')) then
      call check_parameters_for(context, 'dp_alpha with dp_k', [character(len=16) :: 'dp_alpha', 'dp_k'], &
        [character(len=16) :: 'friction_angle', 'cohesion'], error)
      if (allocated(error)) return
      call context%get('dp_alpha', settings%alpha, error)
      call context%get('dp_k', settings%k, error)
      if (allocated(error)) return
    else
      call check_parameters_for(context, "model 'drucker_prager'", [character(len=16) :: 'friction_angle'], &
        [character(len=16) ::], error)
      if (allocated(error)) return
      call context%get('friction_angle', angle, error)
      call context%get('cohesion', cohesion, error)
      if (allocated(error)) return
      call plane_strain_constants(angle * degree, cohesion, settings%alpha, settings%k)
    end if
    call context%get('dilatancy_angle', angle, error)
    if (allocated(error)) return
    call plane_strain_constants(angle * degree, 0.0_dp, settings%alpha_psi, ignored)
    if (settings%alpha_psi > settings%alpha) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'dilatancy_angle')) // &
        '&material: the dilatancy angle must not exceed the friction angle (alpha_psi = ' // &
        to_text(settings%alpha_psi) // ' > alpha = ' // to_text(settings%alpha) // ')')
      return
    end if
    if (settings%alpha <= 0.0_dp .and. settings%k <= 0.0_dp) then
      call fatal_error(error, status_case_error, where(context%path, context%group%line) // &
        '&material: drucker_prager with alpha = 0 and k = 0 has no strength at all; give a friction angle ' // &
        'or a cohesion')
      return
    end if
    call context%get('tension_cracking', settings%tension_cracking, error)
  end subroutine read_drucker_prager

  !> The point update of the solver's return mapping: p = K (eps_v - eps_v^p) from the
  !> volumetric strain and its plastic part (history), then the return to the cone.
  pure subroutine drucker_prager_update(settings, bulk_modulus, shear_modulus, eps_v, history, s, strain, pressure)
    type(drucker_prager_settings_t), intent(in) :: settings
    real(dp), intent(in) :: bulk_modulus, shear_modulus, eps_v
    real(dp), intent(inout) :: history, s(6), strain
    real(dp), intent(out) :: pressure

    pressure = bulk_modulus * (eps_v - history)
    call drucker_prager_return(bulk_modulus, shear_modulus, settings%alpha, settings%k, settings%alpha_psi, &
      pressure, s, history, strain, settings%tension_cracking)
  end subroutine drucker_prager_update

  !> alpha and k of the plane-strain fit from an angle (radians) and a cohesion.
  pure subroutine plane_strain_constants(angle, cohesion, alpha, k)
    real(dp), intent(in) :: angle, cohesion
    real(dp), intent(out) :: alpha, k
    real(dp) :: t, root

    t = tan(angle)
    root = sqrt(9.0_dp + 12.0_dp * t * t)
    alpha = t / root
    k = 3.0_dp * cohesion / root
  end subroutine plane_strain_constants

  !> Return (p, s) to the yield cone; eps_v^p and the equivalent plastic strain are updated.
  !> Without `cracking` (default .true.) a state past the apex keeps its pressure, tension
  !> included, and loses only its deviator: the treatment Bui et al. (2008) replace, kept for
  !> stability studies.
  pure subroutine drucker_prager_return(bulk_modulus, shear_modulus, alpha, k, alpha_psi, p, s, &
      plastic_volume, plastic_strain, cracking)
    real(dp), intent(in) :: bulk_modulus, shear_modulus, alpha, k, alpha_psi
    real(dp), intent(inout) :: p, s(6), plastic_volume, plastic_strain
    logical, intent(in), optional :: cracking
    real(dp) :: q, f, d_lambda, q_new, p_trial, p_apex
    logical :: cracks

    cracks = .true.
    if (present(cracking)) cracks = cracking
    p_trial = p
    q = sqrt(max(second_invariant(s), 0.0_dp))
    if (.not. cracks .and. alpha > 0.0_dp) then
      if (p < -k / (3.0_dp * alpha)) then
        plastic_strain = plastic_strain + q / (sqrt(3.0_dp) * shear_modulus)
        s = 0.0_dp
        return
      end if
    end if
    if (alpha > 0.0_dp) then
      p_apex = -k / (3.0_dp * alpha)
      if (p < p_apex) then
        p = p_apex
        plastic_strain = plastic_strain + q / (sqrt(3.0_dp) * shear_modulus)
        s = 0.0_dp
        ! an open crack: the volume it gains is a gap between grains, not plastic volume, so
        ! the pressure comes back only when the material is compacted to where it cracked
        return
      end if
    end if
    f = q - 3.0_dp * alpha * p - k
    if (f <= 0.0_dp) return
    d_lambda = f / (shear_modulus + 9.0_dp * alpha * alpha_psi * bulk_modulus)
    q_new = q - shear_modulus * d_lambda
    p = p + 3.0_dp * bulk_modulus * alpha_psi * d_lambda
    if (q_new <= 0.0_dp .and. alpha > 0.0_dp) then
      ! the return passes the apex (possible only with dilatancy): stop there
      p = -k / (3.0_dp * alpha)
      s = 0.0_dp
    else
      s = s * (max(q_new, 0.0_dp) / q)
    end if
    plastic_strain = plastic_strain + d_lambda / sqrt(3.0_dp)
    plastic_volume = plastic_volume + (p_trial - p) / bulk_modulus
  end subroutine drucker_prager_return

end module drucker_prager
