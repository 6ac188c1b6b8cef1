!> The &reference group: what the studies measure the case against.
module reference_group
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use group_reader, only: group_reader_t, only_parameters, entry_line, given, where
  use case_type, only: case_t
  implicit none
  private
  public :: read_reference

contains

  !> The case's reference (what the studies measure it against). Nothing in the solver depends on
  !> it; it is checked here so that a study never starts on a reference it cannot evaluate.
  subroutine read_reference(context, case, error)
    type(group_reader_t), intent(inout) :: context
    type(case_t), intent(inout) :: case
    type(error_t), allocatable, intent(out) :: error
    character(len=:), allocatable :: metric, source
    real(dp) :: value
    real(dp), allocatable :: window(:)

    call context%get('metric', metric, error)
    call context%get('source', source, error)
    if (allocated(error)) return
    if (metric == 'riemann_l1') then
      call only_parameters(context, "metric 'riemann_l1'", [character(len=8) :: 'metric', 'window', 'source'], &
        error)
      if (allocated(error)) return
      if (case%run%dimension /= 1) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'metric')) // &
          "&reference: metric 'riemann_l1' needs dimension = 1")
        return
      end if
      call context%get('window', window, error)
      if (allocated(error)) return
      if (size(window) /= 2) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'window')) // &
          "&reference: window needs two values x_min, x_max")
        return
      end if
      if (window(2) <= window(1)) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'window')) // &
          "&reference: window = " // to_text(window(1)) // ", " // to_text(window(2)) // &
          ": x_max must exceed x_min")
        return
      end if
    else
      call only_parameters(context, "metric '" // metric // "'", [character(len=8) :: 'metric', 'value', 'source'], &
        error)
      if (allocated(error)) return
      if (.not. given(context, 'value')) then
        call fatal_error(error, status_case_error, where(context%path, context%group%line) // &
          "&reference: metric '" // metric // "' needs its reference value (value = ..., > 0)")
        return
      end if
      call context%get('value', value, error)
      if (allocated(error)) return
    end if
  end subroutine read_reference

end module reference_group
