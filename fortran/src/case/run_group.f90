!> The &run group: what is simulated and for how long.
module run_group
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use group_reader, only: group_reader_t, check_parameters_for, entry_line, given, where
  use case_type, only: case_t
  implicit none
  private
  public :: read_run

contains

  subroutine read_run(context, case, error)
    type(group_reader_t), intent(inout) :: context
    type(case_t), intent(inout) :: case
    type(error_t), allocatable, intent(out) :: error

    call context%get('name', case%run%name, error)
    call context%get('dimension', case%run%dimension, error)
    call context%get('geometry', case%run%geometry, error)
    if (allocated(error)) return
    case%run%axisymmetric = case%run%geometry == 'axisymmetric'
    if (case%run%axisymmetric .and. case%run%dimension /= 2) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'geometry')) // &
        "&run: geometry = 'axisymmetric' needs dimension = 2 (coordinates r, z); dimension is " // &
        to_text(case%run%dimension))
      return
    end if
    if (case%run%axisymmetric) then
      call context%get('axis_mirror', case%run%axis_mirror, error)
      if (allocated(error)) return
    else if (given(context, 'axis_mirror')) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'axis_mirror')) // &
        "&run: axis_mirror is used only with geometry = 'axisymmetric'")
      return
    end if
    call context%get('t_end', case%run%t_end, error)
    call context%get('n_steps', case%run%n_steps, error)
    call context%get('dt', case%run%dt, error)
    call context%get('cfl', case%run%cfl, error)
    call context%get('dt_min', case%run%dt_min, error)
    call context%get('output_interval', case%run%output_interval, error)
    call context%get('progress_interval', case%run%progress_interval, error)
    call context%get('rebalance_threshold', case%run%rebalance_threshold, error)
    call context%get_vector('gravity', case%run%dimension, case%run%gravity, error)
    call context%get('allow_unstable', case%run%allow_unstable, error)
    call context%get('damping', case%run%damping, error)
    call context%get('damping_time', case%run%damping_time, error)
    if (allocated(error)) return
    if (given(context, 'domain_min') .or. given(context, 'domain_max')) then
      call check_parameters_for(context, 'a domain', [character(len=12) :: 'domain_min', 'domain_max'], &
        [character(len=12) ::], error)
      if (allocated(error)) return
      call context%get_vector('domain_min', case%run%dimension, case%run%domain_min, error)
      call context%get_vector('domain_max', case%run%dimension, case%run%domain_max, error)
      if (allocated(error)) return
      if (any(case%run%domain_max(1:case%run%dimension) <= case%run%domain_min(1:case%run%dimension))) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'domain_max')) // &
          '&run: domain_max must exceed domain_min in every direction')
        return
      end if
      case%run%has_domain = .true.
    end if
    if (case%run%t_end <= 0.0_dp .and. case%run%n_steps <= 0) then
      call fatal_error(error, status_case_error, where(context%path, context%group%line) // &
        "&run: the run has no end: set t_end > 0 or n_steps > 0")
      return
    end if
  end subroutine read_run

end module run_group
