!> Reading one namelist group of a case against the parameter table: a reader holds the
!> group's entries and the table, and its getters find a parameter (or its table default), convert
!> it, check it against the table's range or choices and record the value as resolved. Choices map
!> to the solver's integer codes through the table's own choice list (get_choice), so a choice
!> added to the table without a code is an error, not a silent default. Every message names the
!> file, line, group, parameter, the bad value and what is allowed. A getter called with an error
!> already set reads nothing, so a run of getters needs one test of the error after it.
module group_reader
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use parameters, only: param_def_t, find_parameter, allowed_text, resolved_param_t
  use namelist_parser, only: nml_group_t, split_items, lower_case
  implicit none
  private
  public :: group_reader_t, open_group, check_parameters_for, only_parameters, check_table, given, &
    entry_line, where, is_choice, unquote

  !> One group of the case file as the getters read it.
  type :: group_reader_t
    character(len=:), allocatable :: path
    character(len=:), allocatable :: prefix     !< 'run' or 'particles(2)', for the record
    type(nml_group_t) :: group
    logical :: present = .false.               !< false: the group is absent, defaults apply
    type(param_def_t), allocatable :: table(:)
    type(resolved_param_t), allocatable :: resolved(:)   !< every value read, given or defaulted
  contains
    procedure, private :: get_string, get_integer, get_real, get_logical, get_list
    generic :: get => get_string, get_integer, get_real, get_logical, get_list
    procedure :: get_vector
    procedure :: get_choice
  end type group_reader_t

  !> A parameter as found in the group: its table row, its text (the default's where the group
  !> does not set it), that text's items and the line it stands on.
  type :: found_t
    type(param_def_t) :: def
    character(len=:), allocatable :: raw
    character(len=256), allocatable :: items(:)
    integer :: n = 0, line = 0
  end type found_t

contains

  subroutine get_string(self, name, value, error)
    class(group_reader_t), intent(inout) :: self
    character(len=*), intent(in) :: name
    character(len=:), allocatable, intent(out) :: value
    type(error_t), allocatable, intent(inout) :: error   !< already set: nothing is read
    type(found_t) :: found

    call fetch(self, name, found, error)
    if (allocated(error)) return
    if (found%n /= 1) then
      call bad_value(self, found, 'expected one text value', error)
      return
    end if
    value = unquote(trim(found%items(1)))
    if (len(found%def%choices) > 0) then
      value = trim(lower_case(value))
      if (.not. is_choice(value, found%def%choices)) then
        call bad_value(self, found, 'not an allowed choice', error)
        return
      end if
    end if
    call record(self, found%def, text=value)
  end subroutine get_string

  subroutine get_integer(self, name, value, error)
    class(group_reader_t), intent(inout) :: self
    character(len=*), intent(in) :: name
    integer, intent(out) :: value
    type(error_t), allocatable, intent(inout) :: error   !< already set: nothing is read
    type(found_t) :: found
    integer :: iostat

    value = 0
    call fetch(self, name, found, error)
    if (allocated(error)) return
    iostat = 1
    if (found%n == 1) then
      if (verify(trim(found%items(1)), '+-0123456789') == 0) read (found%items(1), *, iostat=iostat) value
    end if
    if (iostat /= 0) then
      call bad_value(self, found, 'expected one integer', error)
      return
    end if
    call check_range(self, found, real(value, dp), error)
    if (allocated(error)) return
    call record(self, found%def, values=[real(value, dp)])
  end subroutine get_integer

  subroutine get_real(self, name, value, error)
    class(group_reader_t), intent(inout) :: self
    character(len=*), intent(in) :: name
    real(dp), intent(out) :: value
    type(error_t), allocatable, intent(inout) :: error   !< already set: nothing is read
    type(found_t) :: found
    integer :: iostat

    value = 0.0_dp
    call fetch(self, name, found, error)
    if (allocated(error)) return
    iostat = 1
    if (found%n == 1) call read_number(found%items(1), value, iostat)
    if (iostat /= 0) then
      call bad_value(self, found, 'expected one number', error)
      return
    end if
    call check_range(self, found, value, error)
    if (allocated(error)) return
    call record(self, found%def, values=[value])
  end subroutine get_real

  subroutine get_logical(self, name, value, error)
    class(group_reader_t), intent(inout) :: self
    character(len=*), intent(in) :: name
    logical, intent(out) :: value
    type(error_t), allocatable, intent(inout) :: error   !< already set: nothing is read
    type(found_t) :: found
    logical :: known

    value = .false.
    call fetch(self, name, found, error)
    if (allocated(error)) return
    known = found%n == 1
    if (known) then
      select case (lower_case(trim(found%items(1))))
      case ('.true.', 't', '.t.', 'true')
        value = .true.
      case ('.false.', 'f', '.f.', 'false')
        value = .false.
      case default
        known = .false.
      end select
    end if
    if (.not. known) then
      call bad_value(self, found, 'expected .true. or .false.', error)
      return
    end if
    call record(self, found%def, values=[merge(1.0_dp, 0.0_dp, value)])
  end subroutine get_logical

  !> A vector takes 1 to `dim` components; the rest stay 0.
  subroutine get_vector(self, name, dim, value, error)
    class(group_reader_t), intent(inout) :: self
    character(len=*), intent(in) :: name
    integer, intent(in) :: dim
    real(dp), intent(out) :: value(3)
    type(error_t), allocatable, intent(inout) :: error   !< already set: nothing is read
    type(found_t) :: found

    value = 0.0_dp
    call fetch(self, name, found, error)
    if (allocated(error)) return
    if (found%n < 1 .or. found%n > dim) then
      call bad_value(self, found, 'expected 1 to ' // to_text(dim) // ' numbers (one per dimension)', error)
      return
    end if
    call read_numbers(self, found, 'component ', value(1:found%n), error)
    if (allocated(error)) return
    ! A single value given for a vector that defaults to 0 sets the first component only.
    call record(self, found%def, values=value(1:dim))
  end subroutine get_vector

  !> A table column: 2 to 100 numbers.
  subroutine get_list(self, name, value, error)
    class(group_reader_t), intent(inout) :: self
    character(len=*), intent(in) :: name
    real(dp), allocatable, intent(out) :: value(:)
    type(error_t), allocatable, intent(inout) :: error   !< already set: nothing is read
    type(found_t) :: found

    call fetch(self, name, found, error)
    if (allocated(error)) return
    if (found%n < 2 .or. found%n > 100) then
      call bad_value(self, found, 'expected 2 to 100 numbers, found ' // to_text(found%n), error)
      return
    end if
    allocate (value(found%n))
    call read_numbers(self, found, 'value ', value, error)
    if (allocated(error)) return
    call record(self, found%def, values=value)
  end subroutine get_list

  !> The parameter's text (or its default) and its items; nothing when `error` is already set.
  subroutine fetch(self, name, found, error)
    class(group_reader_t), intent(in) :: self
    character(len=*), intent(in) :: name
    type(found_t), intent(out) :: found
    type(error_t), allocatable, intent(inout) :: error

    if (allocated(error)) return
    call lookup(self, name, found%def, found%raw, found%line, error)
    if (allocated(error)) return
    call split_items(found%raw, found%items, found%n)
  end subroutine fetch

  !> The found items as numbers (a NaN is refused); `what` names an item in the message.
  subroutine read_numbers(self, found, what, value, error)
    class(group_reader_t), intent(in) :: self
    type(found_t), intent(in) :: found
    character(len=*), intent(in) :: what
    real(dp), intent(out) :: value(:)
    type(error_t), allocatable, intent(inout) :: error
    integer :: k, iostat

    do k = 1, size(value)
      call read_number(found%items(k), value(k), iostat)
      if (iostat /= 0 .or. value(k) /= value(k)) then
        call bad_value(self, found, what // to_text(k) // " '" // trim(found%items(k)) // "' is not a number", &
          error)
        return
      end if
    end do
  end subroutine read_numbers

  !> Find the raw text of a parameter, or its default; fail if a required one is missing.
  subroutine lookup(self, name, def, raw, line, error)
    class(group_reader_t), intent(in) :: self
    character(len=*), intent(in) :: name
    type(param_def_t), intent(out) :: def
    character(len=:), allocatable, intent(out) :: raw
    integer, intent(out) :: line
    type(error_t), allocatable, intent(out) :: error
    integer :: index, k

    index = find_parameter(self%table, self%group%name, name)
    def = self%table(index)
    line = self%group%line
    if (self%present) then
      do k = 1, size(self%group%entries)
        if (self%group%entries(k)%key == name) then
          raw = self%group%entries(k)%value
          line = self%group%entries(k)%line
          if (len_trim(raw) == 0) then
            call fatal_error(error, status_case_error, where(self%path, line) // "&" // &
              self%group%name // ": parameter '" // name // "' has no value; allowed: " // &
              allowed_text(def) // " (" // def%help // ")")
          end if
          return
        end if
      end do
    end if
    if (def%required) then
      call fatal_error(error, status_case_error, where(self%path, self%group%line) // "&" // &
        self%group%name // ": required parameter '" // name // "' is missing (" // def%help // &
        "; unit " // def%unit // "; allowed: " // allowed_text(def) // ")")
      return
    end if
    raw = def%default
  end subroutine lookup

  subroutine check_range(self, found, value, error)
    class(group_reader_t), intent(in) :: self
    type(found_t), intent(in) :: found
    real(dp), intent(in) :: value
    type(error_t), allocatable, intent(out) :: error
    logical :: inside

    inside = value == value
    if (found%def%has_lower) then
      if (found%def%lower_inclusive) then
        inside = inside .and. value >= found%def%lower
      else
        inside = inside .and. value > found%def%lower
      end if
    end if
    if (found%def%has_upper) then
      if (found%def%upper_inclusive) then
        inside = inside .and. value <= found%def%upper
      else
        inside = inside .and. value < found%def%upper
      end if
    end if
    if (.not. inside) call bad_value(self, found, 'out of range', error)
  end subroutine check_range

  subroutine bad_value(self, found, reason, error)
    class(group_reader_t), intent(in) :: self
    type(found_t), intent(in) :: found
    character(len=*), intent(in) :: reason
    type(error_t), allocatable, intent(inout) :: error

    call fatal_error(error, status_case_error, where(self%path, found%line) // "&" // self%group%name // &
      ": " // found%def%name // " = " // trim(found%raw) // ": " // reason // "; allowed: " // &
      allowed_text(found%def) // " (" // found%def%help // ", unit " // found%def%unit // ")")
  end subroutine bad_value

  subroutine record(self, def, text, values)
    class(group_reader_t), intent(inout) :: self
    type(param_def_t), intent(in) :: def
    character(len=*), intent(in), optional :: text
    real(dp), intent(in), optional :: values(:)
    type(resolved_param_t) :: item

    item%key = self%prefix // '.' // def%name
    item%kind = def%kind
    item%text = ''
    if (present(text)) item%text = text
    if (present(values)) then
      item%values = values
    else
      allocate (item%values(0))
    end if
    self%resolved = [self%resolved, item]
  end subroutine record

  subroutine open_group(path, groups, name, instance, context, table)
    character(len=*), intent(in) :: path
    type(nml_group_t), intent(in) :: groups(:)
    character(len=*), intent(in) :: name
    integer, intent(in) :: instance
    type(group_reader_t), intent(out) :: context
    type(param_def_t), intent(in) :: table(:)   !< the parameter table the getters check against
    integer :: k

    context%path = path
    context%table = table
    allocate (context%resolved(0))
    context%prefix = name
    context%present = .false.
    context%group%name = name
    context%group%line = 0
    allocate (context%group%entries(0))
    do k = 1, size(groups)
      if (trim(groups(k)%name) == name .and. groups(k)%instance == instance) then
        context%group = groups(k)
        context%group%name = name
        context%present = .true.
        return
      end if
    end do
  end subroutine open_group

  !> Parameters that `what` (a shape, a model) needs must be given; parameters that belong to
  !> something else must not be: a case switches on only what it asks for.
  subroutine check_parameters_for(context, what, needed, foreign, error)
    class(group_reader_t), intent(in) :: context
    character(len=*), intent(in) :: what
    character(len=*), intent(in) :: needed(:), foreign(:)
    type(error_t), allocatable, intent(out) :: error
    integer :: k

    do k = 1, size(needed)
      if (.not. given(context, trim(needed(k)))) then
        call fatal_error(error, status_case_error, where(context%path, context%group%line) // &
          "&" // context%group%name // ": " // what // " needs '" // trim(needed(k)) // "'")
        return
      end if
    end do
    do k = 1, size(foreign)
      if (given(context, trim(foreign(k)))) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, trim(foreign(k)))) // &
          "&" // context%group%name // ": '" // trim(foreign(k)) // "' is not used by " // what)
        return
      end if
    end do
  end subroutine check_parameters_for

  !> Every parameter given in the group besides id and model must be one the model uses.
  subroutine only_parameters(context, what, allowed, error)
    class(group_reader_t), intent(in) :: context
    character(len=*), intent(in) :: what
    character(len=*), intent(in) :: allowed(:)
    type(error_t), allocatable, intent(out) :: error
    integer :: k

    if (.not. context%present) return
    do k = 1, size(context%group%entries)
      associate (key => context%group%entries(k)%key)
        if (key == 'id' .or. key == 'model') cycle
        if (any(allowed == key)) cycle
        call fatal_error(error, status_case_error, where(context%path, context%group%entries(k)%line) // &
          "&" // context%group%name // ": '" // key // "' is not used by " // what)
        return
      end associate
    end do
  end subroutine only_parameters

  !> Two columns of a table: same length, the first strictly increasing, the second increasing
  !> too when `both_increasing`.
  subroutine check_table(context, first_name, first, second_name, second, both_increasing, error)
    class(group_reader_t), intent(in) :: context
    character(len=*), intent(in) :: first_name, second_name
    real(dp), intent(in) :: first(:), second(:)
    logical, intent(in) :: both_increasing
    type(error_t), allocatable, intent(out) :: error
    integer :: k

    if (size(first) /= size(second)) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, second_name)) // &
        '&material: ' // second_name // ' has ' // to_text(size(second)) // ' values but ' // first_name // &
        ' has ' // to_text(size(first)))
      return
    end if
    do k = 2, size(first)
      if (first(k) <= first(k - 1)) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, first_name)) // &
          '&material: ' // first_name // ' must increase; value ' // to_text(k) // ' = ' // to_text(first(k)) // &
          ' <= ' // to_text(first(k - 1)))
        return
      end if
      if (both_increasing .and. second(k) <= second(k - 1)) then
        call fatal_error(error, status_case_error, where(context%path, entry_line(context, second_name)) // &
          '&material: ' // second_name // ' must increase (a loading curve that is not increasing has no ' // &
          'physical sense); value ' // to_text(k) // ' = ' // to_text(second(k)) // ' <= ' // to_text(second(k - 1)))
        return
      end if
    end do
  end subroutine check_table

  !> Whether the group sets the parameter itself (rather than leaving it at its default).
  logical function given(context, name)
    class(group_reader_t), intent(in) :: context
    character(len=*), intent(in) :: name

    given = entry_index(context, name) > 0
  end function given

  !> The line of the parameter's entry, or of the group where it has none.
  integer function entry_line(context, name) result(line)
    class(group_reader_t), intent(in) :: context
    character(len=*), intent(in) :: name
    integer :: k

    line = context%group%line
    k = entry_index(context, name)
    if (k > 0) line = context%group%entries(k)%line
  end function entry_line

  !> The parameter's position among the group's entries (the last, should it repeat); 0 if none.
  integer function entry_index(context, name) result(found)
    class(group_reader_t), intent(in) :: context
    character(len=*), intent(in) :: name
    integer :: k

    found = 0
    if (.not. context%present) return
    do k = 1, size(context%group%entries)
      if (context%group%entries(k)%key == name) found = k
    end do
  end function entry_index

  !> A real from text; Fortran's d exponent is accepted, anything else that is not a number fails.
  subroutine read_number(text, value, iostat)
    character(len=*), intent(in) :: text
    real(dp), intent(out) :: value
    integer, intent(out) :: iostat

    value = 0.0_dp
    iostat = 1
    if (verify(trim(text), '+-.0123456789eEdD') /= 0 .or. len_trim(text) == 0) return
    if (scan(trim(text), '0123456789') == 0) return
    read (text, *, iostat=iostat) value
  end subroutine read_number

  logical function is_choice(value, choices)
    character(len=*), intent(in) :: value, choices
    is_choice = index('|' // choices // '|', '|' // value // '|') > 0 .and. len(value) > 0 &
      .and. index(value, '|') == 0
  end function is_choice

  function unquote(text) result(value)
    character(len=*), intent(in) :: text
    character(len=:), allocatable :: value
    integer :: n

    n = len(text)
    value = text
    if (n >= 2) then
      if ((text(1:1) == "'" .and. text(n:n) == "'") .or. (text(1:1) == '"' .and. text(n:n) == '"')) &
        value = text(2:n - 1)
    end if
  end function unquote

  function where(path, line) result(text)
    character(len=*), intent(in) :: path
    integer, intent(in) :: line
    character(len=:), allocatable :: text
    text = path // ':' // to_text(line) // ': '
  end function where

  !> A text parameter with a table choice list, mapped to its code: codes(k) belongs to the k-th
  !> choice of the table. A table whose choice count differs from the codes is refused, naming
  !> the parameter, so that no choice can go unmapped.
  subroutine get_choice(self, name, codes, value, error, text)
    class(group_reader_t), intent(inout) :: self
    character(len=*), intent(in) :: name
    integer, intent(in) :: codes(:)
    integer, intent(out) :: value
    type(error_t), allocatable, intent(inout) :: error   !< already set: nothing is read
    character(len=:), allocatable, intent(out), optional :: text
    character(len=:), allocatable :: chosen, choices
    integer :: k, count, start, bar

    if (allocated(error)) return
    value = 0
    k = 0
    call self%get(name, chosen, error)
    if (allocated(error)) return
    if (present(text)) text = chosen
    choices = self%table(find_parameter(self%table, self%group%name, name))%choices
    count = 0
    start = 1
    do
      bar = index(choices(start:), '|')
      count = count + 1
      if (bar == 0) then
        if (choices(start:) == chosen) k = count
        exit
      end if
      if (choices(start:start + bar - 2) == chosen) k = count
      start = start + bar
    end do
    if (count /= size(codes) .or. k == 0) then
      call fatal_error(error, status_case_error, '&' // self%group%name // ': parameter ' // name // ' has ' // &
        to_text(count) // ' choices in the parameter table but the reader maps ' // to_text(size(codes)))
      return
    end if
    value = codes(k)
  end subroutine get_choice

end module group_reader
