!> Number-to-text conversion for messages.
module strings
  use kinds, only: dp
  implicit none
  private
  public :: to_text

  interface to_text
    module procedure integer_to_text, real_to_text
  end interface to_text

contains

  function integer_to_text(value) result(text)
    integer, intent(in) :: value
    character(len=:), allocatable :: text
    character(len=24) :: buffer
    write (buffer, '(i0)') value
    text = trim(buffer)
  end function integer_to_text

  !> Shortest round-trip-safe form is not needed in messages: 10 significant digits.
  function real_to_text(value) result(text)
    real(dp), intent(in) :: value
    character(len=:), allocatable :: text
    character(len=32) :: buffer
    write (buffer, '(es0.9)') value
    if (abs(value) >= 1.0e-4_dp .and. abs(value) < 1.0e6_dp .or. value == 0.0_dp) write (buffer, '(g0.10)') value
    text = trim(adjustl(buffer))
  end function real_to_text

end module strings
