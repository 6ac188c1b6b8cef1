!> A reader for the namelist subset that case files use, written so that every error can name
!> the file and line. Fortran's own namelist READ reports neither the line nor the bad value, and
!> it cannot tell which group instance a repeated group came from.
!>
!> Accepted: `&group` ... `/` (or `&end`), `name = value`, several assignments per line separated
!> by commas or blanks, values spanning lines, lists `a, b, c`, strings in '...' or "...",
!> `!` comments. Values are kept as text; the case reader converts and checks them.
module namelist_parser
  use errors, only: error_t, fatal_error, status_case_error
  implicit none
  private
  public :: nml_entry_t, nml_group_t, parse_namelist_file, split_items, lower_case

  type :: nml_entry_t
    character(len=:), allocatable :: key
    character(len=:), allocatable :: value
    integer :: line = 0
  end type nml_entry_t

  type :: nml_group_t
    character(len=:), allocatable :: name
    integer :: line = 0
    integer :: instance = 1          !< 1 for the first group of its name, 2 for the second, ...
    type(nml_entry_t), allocatable :: entries(:)
  end type nml_group_t

contains

  !> Read `path` into groups. `text` returns the whole file, for the results file's record.
  subroutine parse_namelist_file(path, groups, text, error)
    character(len=*), intent(in) :: path
    type(nml_group_t), allocatable, intent(out) :: groups(:)
    character(len=:), allocatable, intent(out) :: text
    type(error_t), allocatable, intent(out) :: error

    character(len=:), allocatable :: body, line
    integer, allocatable :: body_lines(:)
    integer :: unit, iostat, line_number, group_line, k, n
    character(len=512) :: iomsg
    logical :: exists, in_group
    character(len=:), allocatable :: group_name

    allocate (groups(0))
    text = ''
    inquire (file=path, exist=exists)
    if (.not. exists) then
      call fatal_error(error, status_case_error, "case file '" // path // "' does not exist")
      return
    end if
    open (newunit=unit, file=path, status='old', action='read', iostat=iostat, iomsg=iomsg)
    if (iostat /= 0) then
      call fatal_error(error, status_case_error, "cannot open case file '" // path // "': " // trim(iomsg))
      return
    end if

    in_group = .false.
    line_number = 0
    group_line = 0
    body = ''
    allocate (body_lines(0))
    do
      call read_line(unit, line, iostat)
      if (iostat /= 0) exit
      line_number = line_number + 1
      text = text // line // new_line('a')
      line = strip_comment(line)
      k = 1
      do while (k <= len(line))
        if (.not. in_group) then
          ! Outside a group only blanks and the start of a group may appear.
          if (line(k:k) == ' ' .or. line(k:k) == achar(9)) then
            k = k + 1
            cycle
          end if
          if (line(k:k) /= '&' .and. line(k:k) /= '$') then
            call fatal_error(error, status_case_error, location(path, line_number) // &
              "expected the start of a group such as '&run', found '" // trim(line(k:)) // "'")
            close (unit)
            return
          end if
          n = k + 1
          do while (n <= len(line))
            if (verify(line(n:n), 'abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_') /= 0) exit
            n = n + 1
          end do
          group_name = lower_case(line(k + 1:n - 1))
          if (len(group_name) == 0) then
            call fatal_error(error, status_case_error, location(path, line_number) // &
              "'&' must be followed by a group name")
            close (unit)
            return
          end if
          in_group = .true.
          group_line = line_number
          body = ''
          deallocate (body_lines)
          allocate (body_lines(0))
          k = n
        else
          n = group_end(line, k)
          if (n == 0) then
            body = body // line(k:) // ' '
            body_lines = [body_lines, spread(line_number, 1, len(line) - k + 2)]
            k = len(line) + 1
          else
            body = body // line(k:n - 1) // ' '
            body_lines = [body_lines, spread(line_number, 1, n - k + 1)]
            call add_group(groups, group_name, group_line, body, body_lines, path, error)
            if (allocated(error)) then
              close (unit)
              return
            end if
            in_group = .false.
            if (line(n:n) == '/') then
              k = n + 1
            else
              k = n + 4   ! '&end'
            end if
          end if
        end if
      end do
    end do
    close (unit)
    if (in_group) then
      call fatal_error(error, status_case_error, location(path, group_line) // "group '&" // &
        group_name // "' is not closed with '/'")
      return
    end if
  end subroutine parse_namelist_file

  !> 'file:line: ' prefix of messages.
  function location(path, line_number) result(text)
    character(len=*), intent(in) :: path
    integer, intent(in) :: line_number
    character(len=:), allocatable :: text
    character(len=16) :: buffer

    write (buffer, '(i0)') line_number
    text = path // ':' // trim(buffer) // ': '
  end function location

  !> Read one record of any length.
  subroutine read_line(unit, line, iostat)
    integer, intent(in) :: unit
    character(len=:), allocatable, intent(out) :: line
    integer, intent(out) :: iostat
    character(len=256) :: chunk
    integer :: got

    line = ''
    do
      read (unit, '(a)', advance='no', iostat=iostat, size=got) chunk
      line = line // chunk(1:got)
      if (is_iostat_eor(iostat)) then
        iostat = 0
        return
      end if
      if (iostat /= 0) return
    end do
  end subroutine read_line

  !> Drop a '!' comment that is not inside a string.
  function strip_comment(line) result(stripped)
    character(len=*), intent(in) :: line
    character(len=:), allocatable :: stripped
    integer, allocatable :: marks(:)

    marks = outside_quotes(line, '!')
    if (size(marks) > 0) then
      stripped = line(1:marks(1) - 1)
    else
      stripped = line
    end if
  end function strip_comment

  !> Position of the group terminator ('/' or '&end') at or after `start` outside strings; 0 if none.
  function group_end(line, start) result(position)
    character(len=*), intent(in) :: line
    integer, intent(in) :: start
    integer :: position
    integer, allocatable :: marks(:)
    integer :: k, at

    position = 0
    marks = outside_quotes(line(start:), '/&')
    do k = 1, size(marks)
      at = start + marks(k) - 1
      if (line(at:at) == '/' .or. lower_case(line(at:min(at + 3, len(line)))) == '&end') then
        position = at
        return
      end if
    end do
  end function group_end

  !> Positions in `text` of the characters of `marks` that stand outside '...' and "..." strings.
  pure function outside_quotes(text, marks) result(positions)
    character(len=*), intent(in) :: text, marks
    integer, allocatable :: positions(:)
    character :: quote
    integer :: k

    allocate (positions(0))
    quote = ' '
    do k = 1, len(text)
      if (quote /= ' ') then
        if (text(k:k) == quote) quote = ' '
      else if (text(k:k) == "'" .or. text(k:k) == '"') then
        quote = text(k:k)
      else if (index(marks, text(k:k)) > 0) then
        positions = [positions, k]
      end if
    end do
  end function outside_quotes

  !> Split a group body into `name = value` entries and append the group.
  subroutine add_group(groups, name, line, body, body_lines, path, error)
    type(nml_group_t), allocatable, intent(inout) :: groups(:)
    character(len=*), intent(in) :: name, body, path
    integer, intent(in) :: line, body_lines(:)
    type(error_t), allocatable, intent(out) :: error

    type(nml_group_t) :: group
    integer, allocatable :: equals(:)
    integer :: k, count_equal, key_start, key_end, value_start, value_end, next_key_start

    group%name = name
    group%line = line
    group%instance = 1 + count([(groups(k)%name == name, k = 1, size(groups))])
    allocate (group%entries(0))

    ! Positions of '=' outside strings: each one follows a key.
    equals = outside_quotes(body, '=')
    count_equal = size(equals)
    if (count_equal == 0) then
      if (len_trim(body) > 0) then
        call fatal_error(error, status_case_error, location(path, first_line(body, body_lines, 1)) // &
          "in '&" // name // "': expected 'name = value', found '" // trim(adjustl(body)) // "'")
        return
      end if
      groups = [groups, group]
      return
    end if

    ! The text before the first '=' must be exactly one key.
    call key_before(body, 1, equals(1), key_start, key_end)
    if (len_trim(body(1:max(key_start - 1, 0))) > 0 .or. key_end < key_start) then
      call fatal_error(error, status_case_error, location(path, first_line(body, body_lines, 1)) // &
        "in '&" // name // "': expected 'name = value', found '" // trim(adjustl(body(1:equals(1)))) // "'")
      return
    end if
    do k = 1, count_equal
      value_start = equals(k) + 1
      if (k < count_equal) then
        ! The value runs up to the key in front of the next '='.
        call key_before(body, value_start, equals(k + 1), next_key_start, value_end)
        if (value_end < next_key_start) then
          call fatal_error(error, status_case_error, location(path, body_lines(equals(k + 1))) // &
            "in '&" // name // "': '=' without a parameter name before it")
          return
        end if
        value_end = next_key_start - 1
      else
        value_end = len(body)
        next_key_start = 0
      end if
      call append_entry(group, lower_case(body(key_start:key_end)), trim_value(body(value_start:value_end)), &
        body_lines(key_start))
      key_start = next_key_start
      if (k < count_equal) call key_before(body, value_start, equals(k + 1), key_start, key_end)
    end do
    groups = [groups, group]
  end subroutine add_group

  !> The key is the last identifier (letters, digits, '_', '%', '(', ')') in body(from:to-1).
  subroutine key_before(body, from, to, key_start, key_end)
    character(len=*), intent(in) :: body
    integer, intent(in) :: from, to
    integer, intent(out) :: key_start, key_end
    integer :: k

    key_end = to - 1
    do while (key_end >= from)
      if (body(key_end:key_end) /= ' ' .and. body(key_end:key_end) /= achar(9)) exit
      key_end = key_end - 1
    end do
    key_start = key_end + 1
    do k = key_end, from, -1
      if (verify(body(k:k), 'abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_%()') /= 0) exit
      key_start = k
    end do
  end subroutine key_before

  function first_line(body, body_lines, from) result(line)
    character(len=*), intent(in) :: body
    integer, intent(in) :: body_lines(:), from
    integer :: line
    integer :: k

    line = body_lines(from)
    do k = from, len(body)
      if (body(k:k) /= ' ') then
        line = body_lines(k)
        return
      end if
    end do
  end function first_line

  !> Trim blanks and one trailing separator comma from a value.
  function trim_value(raw) result(value)
    character(len=*), intent(in) :: raw
    character(len=:), allocatable :: value

    value = trim(adjustl(raw))
    if (len(value) > 0) then
      if (value(len(value):len(value)) == ',') value = trim(value(1:len(value) - 1))
    end if
  end function trim_value

  subroutine append_entry(group, key, value, line)
    type(nml_group_t), intent(inout) :: group
    character(len=*), intent(in) :: key, value
    integer, intent(in) :: line
    type(nml_entry_t) :: item

    item%key = key
    item%value = value
    item%line = line
    group%entries = [group%entries, item]
  end subroutine append_entry

  !> Split a value into items separated by commas or blanks outside strings.
  subroutine split_items(value, items, count)
    character(len=*), intent(in) :: value
    character(len=256), allocatable, intent(out) :: items(:)
    integer, intent(out) :: count
    integer :: k, start
    character :: quote
    logical :: in_item

    allocate (items(0))
    count = 0
    quote = ' '
    in_item = .false.
    start = 1
    do k = 1, len(value) + 1
      if (k <= len(value)) then
        if (quote /= ' ') then
          if (value(k:k) == quote) quote = ' '
          cycle
        end if
        if (value(k:k) == "'" .or. value(k:k) == '"') quote = value(k:k)
        ! anything but a separator belongs to an item (an opening quote starts one too)
        if (index(', ' // achar(9), value(k:k)) == 0) then
          if (.not. in_item) start = k
          in_item = .true.
          cycle
        end if
      end if
      if (in_item) then
        items = [character(len=256) :: items, value(start:k - 1)]
        count = count + 1
        in_item = .false.
      end if
    end do
  end subroutine split_items

  pure function lower_case(text) result(lower)
    character(len=*), intent(in) :: text
    character(len=len(text)) :: lower
    integer :: k, code

    lower = text
    do k = 1, len(text)
      code = iachar(text(k:k))
      if (code >= iachar('A') .and. code <= iachar('Z')) lower(k:k) = achar(code + 32)
    end do
  end function lower_case

end module namelist_parser
