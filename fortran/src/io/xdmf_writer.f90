!> XDMF sidecar `<results stem>.xmf` for a results file, so ParaView (and other XDMF readers)
!> open the particles of every frame as one time series. The sidecar only points into the
!> HDF5 file, by its base name, so the pair can be moved together.
!>
!> Layout (pysph_fortran/results.py `xdmf_text` writes the same text for existing files; a
!> test compares the two): a temporal collection with one Uniform grid per frame `/Step#<k>`,
!> each with its own particle count, holding
!>   - `<Time Value>` = the frame's TimeValue;
!>   - a Polyvertex topology without connectivity (XDMF then numbers the points 0..n-1, so no
!>     index array has to be stored);
!>   - geometry from the separate coordinate datasets: X_Y_Z in 3D, X_Y in 2D; XDMF has no
!>     one-coordinate geometry, so 1D uses X_Y with y computed as the function `$0 - $0` of x
!>     (zero without storing a zero array in the results file);
!>   - every dataset of the frame as a scalar Node attribute (the coordinates too, to colour
!>     by them), in name order (the order a reader of an existing file can reproduce: HDF5
!>     lists a group's members by name), then in 2D and 3D a Vector attribute `velocity`
!>     joined from vx, vy[, vz] (two components in 2D), and for solids a Tensor6 attribute
!>     `stress`: the Cauchy stress sigma = s - p I (tension positive) joined in XDMF's Tensor6
!>     order xx, xy, xz, yy, yz, zz from the stored deviator and pressure. The diagonal entries
!>     are Function items `$0 - $1` of (s_ii, p); in 2D plane strain the out-of-plane shears are
!>     zero, `$0 - $0` of sxx. Nothing is stored twice: every component is computed by the reader.
!>
!> The whole sidecar is rewritten after each frame has been flushed to the HDF5 file, to a
!> temporary name that is then renamed over the old one. A run that fails or is killed at any
!> point therefore leaves a complete sidecar describing exactly the frames that are whole in
!> the HDF5 file. The text grows by one grid per frame, so the total written is quadratic in
!> the frame count, but at a few kB per frame this stays far below the particle data for the
!> frame counts the cases use (a few hundred at most).
module xdmf_writer
  use, intrinsic :: iso_c_binding, only: c_char, c_int, c_null_char
  use kinds, only: dp, i8
  use sorting, only: insertion_sort
  use errors, only: error_t, fatal_error, status_io_error
  use strings, only: to_text
  implicit none
  private
  public :: xdmf_sidecar_t, xdmf_sidecar_path, xdmf_start, xdmf_add_frame

  integer, parameter :: name_length = 32

  !> What the sidecar describes: the frames written so far and their fields.
  type :: xdmf_sidecar_t
    character(len=:), allocatable :: path         !< the .xmf file
    character(len=:), allocatable :: data_file    !< base name of the HDF5 file, as referenced
    integer :: frames = 0
    real(dp), allocatable :: times(:)
    integer, allocatable :: counts(:)
    !> Field names of the first frame in name order, and which of them are integers; every
    !> frame of a run writes the same fields.
    character(len=name_length), allocatable :: names(:)
    logical, allocatable :: is_integer(:)
  end type xdmf_sidecar_t

  interface
    !> C's rename(3): replaces the target in one step on POSIX file systems, unlike a Fortran
    !> delete and reopen (Fortran has no rename; GNU's is an extension).
    function c_rename(old, new) bind(c, name='rename') result(status)
      import :: c_char, c_int
      character(kind=c_char), intent(in) :: old(*), new(*)
      integer(c_int) :: status
    end function c_rename
  end interface

contains

  !> `<stem>.xmf` beside the results file: the last suffix of the file name (a dot neither
  !> first nor last in the name) is replaced, else `.xmf` appended; a results file that is
  !> itself named `*.xmf` gets `.xmf` appended, so the sidecar can never overwrite it.
  function xdmf_sidecar_path(results_path) result(path)
    character(len=*), intent(in) :: results_path
    character(len=:), allocatable :: path
    integer :: slash, dot

    slash = index(results_path, '/', back=.true.)
    dot = index(results_path, '.', back=.true.)
    if (dot > slash + 1 .and. dot < len(results_path)) then
      path = results_path(1:dot - 1) // '.xmf'
    else
      path = results_path // '.xmf'
    end if
    if (path == results_path) path = results_path // '.xmf'
  end function xdmf_sidecar_path

  !> Prepare the sidecar of a new results file and write it with no frames, so a results file
  !> never exists without a readable sidecar.
  subroutine xdmf_start(sidecar, results_path, error)
    type(xdmf_sidecar_t), intent(out) :: sidecar
    character(len=*), intent(in) :: results_path
    type(error_t), allocatable, intent(out) :: error

    sidecar%path = xdmf_sidecar_path(results_path)
    sidecar%data_file = results_path(index(results_path, '/', back=.true.) + 1:)
    sidecar%frames = 0
    allocate (sidecar%times(16), sidecar%counts(16))
    allocate (sidecar%names(0), sidecar%is_integer(0))
    call write_sidecar(sidecar, error)
  end subroutine xdmf_start

  !> Record a frame just flushed to the HDF5 file as group `Step#<frames>` and rewrite the
  !> sidecar.
  subroutine xdmf_add_frame(sidecar, time, count, real_names, int_names, error)
    type(xdmf_sidecar_t), intent(inout) :: sidecar
    real(dp), intent(in) :: time
    integer, intent(in) :: count
    character(len=*), intent(in) :: real_names(:), int_names(:)
    type(error_t), allocatable, intent(out) :: error
    character(len=name_length), allocatable :: names(:)
    logical, allocatable :: is_integer(:)

    call sorted_fields(real_names, int_names, names, is_integer)
    if (sidecar%frames == 0) then
      call move_alloc(names, sidecar%names)
      call move_alloc(is_integer, sidecar%is_integer)
    else if (size(names) /= size(sidecar%names)) then
      call fields_differ(sidecar, error)
      return
    else if (any(names /= sidecar%names)) then
      call fields_differ(sidecar, error)
      return
    end if
    if (sidecar%frames == size(sidecar%times)) call grow(sidecar)
    sidecar%frames = sidecar%frames + 1
    sidecar%times(sidecar%frames) = time
    sidecar%counts(sidecar%frames) = count
    call write_sidecar(sidecar, error)
  end subroutine xdmf_add_frame

  !> The sidecar holds one field list for all frames; describing a frame with the wrong list
  !> would point readers at datasets that do not exist.
  subroutine fields_differ(sidecar, error)
    type(xdmf_sidecar_t), intent(in) :: sidecar
    type(error_t), allocatable, intent(out) :: error

    call fatal_error(error, status_io_error, "cannot describe frame " // to_text(sidecar%frames) // &
      " in '" // sidecar%path // "': its fields differ from frame 0's")
  end subroutine fields_differ

  !> Real and integer field names merged and sorted by name: each name's key is its rank among
  !> the names, and the stable key sort keeps equal names in the order given.
  subroutine sorted_fields(real_names, int_names, names, is_integer)
    character(len=*), intent(in) :: real_names(:), int_names(:)
    character(len=name_length), allocatable, intent(out) :: names(:)
    logical, allocatable, intent(out) :: is_integer(:)
    integer(i8), allocatable :: keys(:)
    integer, allocatable :: order(:)
    integer :: k

    names = [character(len=name_length) :: (adjustl(real_names(k)), k = 1, size(real_names)), &
      (adjustl(int_names(k)), k = 1, size(int_names))]
    is_integer = [spread(.false., 1, size(real_names)), spread(.true., 1, size(int_names))]
    keys = [(int(count(names < names(k)), i8), k = 1, size(names))]
    order = [(k, k = 1, size(names))]
    call insertion_sort(keys, order)
    names = names(order)
    is_integer = is_integer(order)
  end subroutine sorted_fields

  subroutine grow(sidecar)
    type(xdmf_sidecar_t), intent(inout) :: sidecar
    real(dp), allocatable :: times(:)
    integer, allocatable :: counts(:)

    allocate (times(2 * size(sidecar%times)), counts(2 * size(sidecar%counts)))
    times(1:sidecar%frames) = sidecar%times(1:sidecar%frames)
    counts(1:sidecar%frames) = sidecar%counts(1:sidecar%frames)
    call move_alloc(times, sidecar%times)
    call move_alloc(counts, sidecar%counts)
  end subroutine grow

  !> Write the whole sidecar to `<path>.tmp` and rename it over `<path>`.
  subroutine write_sidecar(sidecar, error)
    type(xdmf_sidecar_t), intent(in) :: sidecar
    type(error_t), allocatable, intent(out) :: error
    character(len=:), allocatable :: temporary
    integer :: unit, status, k

    temporary = sidecar%path // '.tmp'
    open (newunit=unit, file=temporary, status='replace', action='write', form='formatted', &
      iostat=status)
    if (status /= 0) then
      call fatal_error(error, status_io_error, "cannot create the XDMF sidecar '" // temporary // "'")
      return
    end if
    call put(unit, '<?xml version="1.0" ?>', status)
    call put(unit, '<Xdmf Version="3.0">', status)
    call put(unit, '  <Domain>', status)
    call put(unit, '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">', status)
    do k = 1, sidecar%frames
      call put_frame(unit, sidecar, k - 1, status)
    end do
    call put(unit, '    </Grid>', status)
    call put(unit, '  </Domain>', status)
    call put(unit, '</Xdmf>', status)
    if (status == 0) then
      close (unit, iostat=status)
    else
      close (unit)
    end if
    if (status == 0) then
      if (c_rename(temporary // c_null_char, sidecar%path // c_null_char) /= 0) status = 1
    end if
    if (status /= 0) call fatal_error(error, status_io_error, "cannot write the XDMF sidecar '" // &
      sidecar%path // "'")
  end subroutine write_sidecar

  !> One Uniform grid: frame `frame` (0-based, the k of `Step#<k>`).
  subroutine put_frame(unit, sidecar, frame, status)
    integer, intent(in) :: unit, frame
    type(xdmf_sidecar_t), intent(in) :: sidecar
    integer, intent(inout) :: status
    character(len=:), allocatable :: group, n
    character(len=32) :: time_text
    integer :: k, dim

    group = 'Step#' // to_text(frame)
    n = to_text(sidecar%counts(frame + 1))
    dim = 1
    if (has_name(sidecar%names, 'y')) dim = 2
    if (has_name(sidecar%names, 'z')) dim = 3
    ! all 17 significant digits, so the time reads back to the same double
    write (time_text, '(es24.16e3)') sidecar%times(frame + 1)
    call put(unit, '      <Grid Name="' // group // '" GridType="Uniform">', status)
    call put(unit, '        <Time Value="' // trim(adjustl(time_text)) // '"/>', status)
    call put(unit, '        <Topology TopologyType="Polyvertex" NumberOfElements="' // n // &
      '" NodesPerElement="1"/>', status)
    select case (dim)
    case (1)
      call put(unit, '        <Geometry GeometryType="X_Y">', status)
      call put(unit, '          ' // data_item(sidecar, group, 'x', n, is_integer=.false.), status)
      call put_function(unit, sidecar, group, n, 10, '$0 - $0', n, ['x'], status)
    case (2)
      call put(unit, '        <Geometry GeometryType="X_Y">', status)
      call put(unit, '          ' // data_item(sidecar, group, 'x', n, is_integer=.false.), status)
      call put(unit, '          ' // data_item(sidecar, group, 'y', n, is_integer=.false.), status)
    case default
      call put(unit, '        <Geometry GeometryType="X_Y_Z">', status)
      call put(unit, '          ' // data_item(sidecar, group, 'x', n, is_integer=.false.), status)
      call put(unit, '          ' // data_item(sidecar, group, 'y', n, is_integer=.false.), status)
      call put(unit, '          ' // data_item(sidecar, group, 'z', n, is_integer=.false.), status)
    end select
    call put(unit, '        </Geometry>', status)
    do k = 1, size(sidecar%names)
      call put_scalar(unit, sidecar, group, trim(sidecar%names(k)), n, sidecar%is_integer(k), status)
    end do
    if (dim >= 2 .and. has_name(sidecar%names, 'vx') .and. has_name(sidecar%names, 'vy') .and. &
        (dim == 2 .or. has_name(sidecar%names, 'vz'))) then
      call put(unit, '        <Attribute Name="velocity" AttributeType="Vector" Center="Node">', status)
      if (dim == 2) then
        call put_function(unit, sidecar, group, n, 10, 'JOIN($0, $1)', n // ' 2', ['vx', 'vy'], status)
      else
        call put_function(unit, sidecar, group, n, 10, 'JOIN($0, $1, $2)', n // ' 3', ['vx', 'vy', 'vz'], status)
      end if
      call put(unit, '        </Attribute>', status)
    end if
    if (has_stress(sidecar%names, dim)) call put_stress(unit, sidecar, group, n, dim, status)
    call put(unit, '      </Grid>', status)
  end subroutine put_frame

  !> True if a frame holds every stored component of a solid's stress in this dimension: the
  !> deviator sxx, syy, szz, sxy (2D plane strain; 3D adds syz, szx) and the pressure p.
  logical function has_stress(names, dim)
    character(len=*), intent(in) :: names(:)
    integer, intent(in) :: dim

    has_stress = .false.
    if (dim < 2) return
    has_stress = has_name(names, 'p') .and. has_name(names, 'sxx') .and. has_name(names, 'syy') .and. &
      has_name(names, 'szz') .and. has_name(names, 'sxy')
    if (dim == 3) has_stress = has_stress .and. has_name(names, 'syz') .and. has_name(names, 'szx')
  end function has_stress

  !> The Tensor6 attribute `stress` = s - p I, in XDMF's order xx, xy, xz, yy, yz, zz.
  subroutine put_stress(unit, sidecar, group, n, dim, status)
    integer, intent(in) :: unit, dim
    type(xdmf_sidecar_t), intent(in) :: sidecar
    character(len=*), intent(in) :: group, n
    integer, intent(inout) :: status
    ! the stored names of the components, in Tensor6 order
    character(len=*), parameter :: components(6) = ['sxx', 'sxy', 'szx', 'syy', 'syz', 'szz']
    integer :: k

    call put(unit, '        <Attribute Name="stress" AttributeType="Tensor6" Center="Node">', status)
    call put(unit, '          <DataItem ItemType="Function" Function="JOIN($0, $1, $2, $3, $4, $5)" ' // &
      'Dimensions="' // n // ' 6">', status)
    do k = 1, size(components)
      if (components(k)(2:2) == components(k)(3:3)) then   ! diagonal: s_ii - p
        call put_normal(unit, sidecar, group, components(k), n, status)
      else if (dim == 2 .and. index(components(k), 'z') > 0) then   ! plane strain: no out-of-plane shear
        call put_zero(unit, sidecar, group, n, status)
      else
        call put(unit, '            ' // data_item(sidecar, group, components(k), n, is_integer=.false.), status)
      end if
    end do
    call put(unit, '          </DataItem>', status)
    call put(unit, '        </Attribute>', status)
  end subroutine put_stress

  !> A normal stress s_ii - p, computed by the reader from the two stored datasets.
  subroutine put_normal(unit, sidecar, group, name, n, status)
    integer, intent(in) :: unit
    type(xdmf_sidecar_t), intent(in) :: sidecar
    character(len=*), intent(in) :: group, name, n
    integer, intent(inout) :: status
    ! set one by one: gfortran's array constructor of a character type-spec with this dummy
    ! wrote past its buffer (valgrind, debug build)
    character(len=len(name)) :: names(2)

    names(1) = name
    names(2) = 'p'
    call put_function(unit, sidecar, group, n, 12, '$0 - $1', n, names, status)
  end subroutine put_normal

  !> A zero component (the out-of-plane shears of plane strain), without storing zeros.
  subroutine put_zero(unit, sidecar, group, n, status)
    integer, intent(in) :: unit
    type(xdmf_sidecar_t), intent(in) :: sidecar
    character(len=*), intent(in) :: group, n
    integer, intent(inout) :: status

    call put_function(unit, sidecar, group, n, 12, '$0 - $0', n, ['sxx'], status)
  end subroutine put_zero

  !> A Function DataItem `formula` of extents `dimensions` over the float datasets `names`
  !> ($0, $1, ... in order), starting `indent` columns in.
  subroutine put_function(unit, sidecar, group, n, indent, formula, dimensions, names, status)
    integer, intent(in) :: unit, indent
    type(xdmf_sidecar_t), intent(in) :: sidecar
    character(len=*), intent(in) :: group, n, formula, dimensions, names(:)
    integer, intent(inout) :: status
    integer :: k

    call put(unit, repeat(' ', indent) // '<DataItem ItemType="Function" Function="' // formula // &
      '" Dimensions="' // dimensions // '">', status)
    do k = 1, size(names)
      call put(unit, repeat(' ', indent + 2) // data_item(sidecar, group, trim(names(k)), n, is_integer=.false.), &
        status)
    end do
    call put(unit, repeat(' ', indent) // '</DataItem>', status)
  end subroutine put_function

  subroutine put_scalar(unit, sidecar, group, name, n, is_integer, status)
    integer, intent(in) :: unit
    type(xdmf_sidecar_t), intent(in) :: sidecar
    character(len=*), intent(in) :: group, name, n
    logical, intent(in) :: is_integer
    integer, intent(inout) :: status

    call put(unit, '        <Attribute Name="' // name // '" AttributeType="Scalar" Center="Node">', status)
    call put(unit, '          ' // data_item(sidecar, group, name, n, is_integer), status)
    call put(unit, '        </Attribute>', status)
  end subroutine put_scalar

  !> A DataItem reading dataset `/group/name` of the results file: float64, or int32 for the
  !> integer fields (the writer stores them as native 32-bit integers).
  function data_item(sidecar, group, name, n, is_integer) result(text)
    type(xdmf_sidecar_t), intent(in) :: sidecar
    character(len=*), intent(in) :: group, name, n
    logical, intent(in) :: is_integer
    character(len=:), allocatable :: text

    if (is_integer) then
      text = '<DataItem Dimensions="' // n // '" NumberType="Int" Precision="4" Format="HDF">'
    else
      text = '<DataItem Dimensions="' // n // '" NumberType="Float" Precision="8" Format="HDF">'
    end if
    text = text // escaped(sidecar%data_file) // ':/' // group // '/' // name // '</DataItem>'
  end function data_item

  logical function has_name(names, name)
    character(len=*), intent(in) :: names(:), name
    has_name = any(names == name)
  end function has_name

  !> The file name as XML text: `&` and `<` would end the text early.
  function escaped(text) result(out)
    character(len=*), intent(in) :: text
    character(len=:), allocatable :: out
    character(len=*), parameter :: special = '&<>'
    character(len=*), parameter :: entities(3) = [character(len=5) :: '&amp;', '&lt;', '&gt;']
    integer :: k, which

    out = ''
    do k = 1, len(text)
      which = index(special, text(k:k))
      if (which > 0) out = out // trim(entities(which))
      if (which == 0) out = out // text(k:k)
    end do
  end function escaped

  !> Write one line unless an earlier write failed; the first failure is kept in `status`.
  subroutine put(unit, line, status)
    integer, intent(in) :: unit
    character(len=*), intent(in) :: line
    integer, intent(inout) :: status

    if (status /= 0) return
    write (unit, '(a)', iostat=status) line
  end subroutine put

end module xdmf_writer
