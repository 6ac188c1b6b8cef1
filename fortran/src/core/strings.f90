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

  !> Ten significant digits at most, trailing zeros dropped: 0.002, 1.5E+08, -3.25.
  function real_to_text(value) result(text)
    real(dp), intent(in) :: value
    character(len=:), allocatable :: text
    character(len=40) :: buffer
    integer :: e_position

    if (value /= value) then
      text = 'NaN'
      return
    end if
    if (abs(value) > huge(value)) then
      text = merge('+Infinity', '-Infinity', value > 0.0_dp)
      return
    end if
    if (value == 0.0_dp) then
      text = '0'
    else if (abs(value) >= 1.0e-3_dp .and. abs(value) < 1.0e6_dp) then
      write (buffer, '(f0.10)') value
      text = strip_zeros(trim(adjustl(buffer)))
      if (text(1:1) == '.') text = '0' // text
      if (text(1:min(2, len(text))) == '-.') text = '-0' // text(2:)
    else
      write (buffer, '(es16.9)') value
      buffer = adjustl(buffer)
      e_position = index(buffer, 'E')
      text = strip_zeros(buffer(1:e_position - 1)) // trim(buffer(e_position:))
    end if
  end function real_to_text

  !> '2.5000' -> '2.5', '3.000' -> '3'
  function strip_zeros(number) result(text)
    character(len=*), intent(in) :: number
    character(len=:), allocatable :: text
    integer :: last

    text = number
    if (index(text, '.') == 0) return
    last = len(text)
    do while (last > 1 .and. text(last:last) == '0')
      last = last - 1
    end do
    if (text(last:last) == '.') last = last - 1
    text = text(1:last)
  end function strip_zeros

end module strings
