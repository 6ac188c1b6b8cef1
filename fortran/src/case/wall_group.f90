!> A &wall group: a rigid frictionless plane whose mirror images the particles see.
module wall_group
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use group_reader, only: group_reader_t, entry_line, where
  use case_type, only: case_t, wall_settings_t
  implicit none
  private
  public :: read_wall

contains

  subroutine read_wall(context, case, wall, error)
    type(group_reader_t), intent(inout) :: context
    type(case_t), intent(inout) :: case
    type(wall_settings_t), intent(out) :: wall
    type(error_t), allocatable, intent(out) :: error
    real(dp) :: length

    call context%get_vector('point', case%run%dimension, wall%point, error)
    call context%get_vector('normal', case%run%dimension, wall%normal, error)
    if (allocated(error)) return
    length = sqrt(sum(wall%normal**2))
    if (length <= 0.0_dp) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'normal')) // &
        '&wall: normal must not be zero')
      return
    end if
    wall%normal = wall%normal / length
  end subroutine read_wall

end module wall_group
