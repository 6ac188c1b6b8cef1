!> Whole arrays and scalars in and out of an HDF5 group, for the results file and its restart
!> record: each array is one dataset of its own shape (the particle index last), each scalar an
!> attribute (an existing attribute of the same name is replaced).
!>
!> The array and scalar calls take an `hdf5_group_t`, which keeps the first failure: once a
!> call on the group has failed the later ones do nothing, so a sequence of calls is checked
!> once at its end, and callers turn a failure into an error with context. Data go to HDF5 as
!> a C address with its HDF5 type, so one routine serves every type and rank; the typed
!> wrappers only name the type and the extents. The attribute calls that take a plain id
!> return a status other than 0 when the HDF5 call failed.
module hdf5_arrays
  use, intrinsic :: iso_c_binding, only: c_ptr, c_loc, c_null_ptr
  use hdf5
  use kinds, only: dp
  implicit none
  private
  public :: hdf5_group_t, enter_group, leave_group, put_array, get_array, put_scalar, get_scalar, put_data, has_member, member_length
  public :: write_string_attribute, write_real_attribute, write_integer_attribute

  !> An open group (or file) and the status of the first failed call on it (0: none failed).
  type :: hdf5_group_t
    integer(hid_t) :: id = -1
    integer :: status = 0
  end type hdf5_group_t

  interface put_array
    module procedure put_real1, put_real2, put_real3, put_int1
  end interface put_array

  interface get_array
    module procedure get_real1, get_real2, get_real3, get_int1
  end interface get_array

  interface put_scalar
    module procedure put_real_scalar, put_int_scalar
  end interface put_scalar

  interface get_scalar
    module procedure get_real_scalar, get_int_scalar
  end interface get_scalar

contains

  logical function has_member(group_id, name)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    integer :: status

    call h5lexists_f(group_id, name, has_member, status)
    if (status /= 0) has_member = .false.
  end function has_member

  !> The last extent (the particle count) of a dataset of rank `rank` (-1 when absent, of
  !> another rank, or unreadable).
  integer function member_length(group_id, name, rank) result(length)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    integer, intent(in) :: rank
    integer(hid_t) :: set_id
    integer(hsize_t) :: dims(rank)
    integer :: status, closed

    length = -1
    call open_set(group_id, name, dims, set_id, status)
    if (set_id < 0) return
    if (status == 0) length = int(dims(rank))
    call h5dclose_f(set_id, closed)
  end function member_length

  !> Create (or open) group `name` of `parent`; when that fails, or `parent` had failed,
  !> `group` fails every call made on it and the failure is the parent's too.
  subroutine enter_group(parent, name, create, group)
    type(hdf5_group_t), intent(inout) :: parent
    character(len=*), intent(in) :: name
    logical, intent(in) :: create
    type(hdf5_group_t), intent(out) :: group

    group%status = parent%status
    if (group%status /= 0) return
    if (create) then
      call h5gcreate_f(parent%id, name, group%id, group%status)
    else
      call h5gopen_f(parent%id, name, group%id, group%status)
    end if
    parent%status = group%status
  end subroutine enter_group

  !> Close a group of enter_group; its first failure (or the close's) becomes the parent's.
  subroutine leave_group(parent, group)
    type(hdf5_group_t), intent(inout) :: parent, group
    integer :: closed

    if (group%id >= 0) then
      call h5gclose_f(group%id, closed)
      if (group%status == 0) group%status = closed
      group%id = -1
    end if
    if (parent%status == 0) parent%status = group%status
  end subroutine leave_group

  !> Dataset `name` of HDF5 type `type_id` and extents `dims`, filled from `buffer`; a dataset
  !> with no elements is created but not written (`buffer` is then not used).
  subroutine put_data(group, name, type_id, dims, buffer)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    integer(hid_t), intent(in) :: type_id
    integer(hsize_t), intent(in) :: dims(:)
    type(c_ptr), intent(in) :: buffer
    integer(hid_t) :: space_id, set_id

    if (group%status /= 0) return
    call h5screate_simple_f(size(dims), dims, space_id, group%status)
    if (group%status == 0) call h5dcreate_f(group%id, name, type_id, space_id, set_id, group%status)
    if (group%status == 0) call h5sclose_f(space_id, group%status)
    if (group%status == 0 .and. product(dims) > 0) call h5dwrite_f(set_id, type_id, buffer, group%status)
    if (group%status == 0) call h5dclose_f(set_id, group%status)
  end subroutine put_data

  ! Zero-sized arrays are not stored: get_array then leaves them at zero particles.

  subroutine put_real1(group, name, a)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    real(dp), intent(in), target, contiguous :: a(:)
    if (size(a) > 0) call put_data(group, name, H5T_NATIVE_DOUBLE, shape(a, kind=hsize_t), c_loc(a))
  end subroutine put_real1

  subroutine put_real2(group, name, a)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    real(dp), intent(in), target, contiguous :: a(:, :)
    if (size(a) > 0) call put_data(group, name, H5T_NATIVE_DOUBLE, shape(a, kind=hsize_t), c_loc(a))
  end subroutine put_real2

  subroutine put_real3(group, name, a)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    real(dp), intent(in), target, contiguous :: a(:, :, :)
    if (size(a) > 0) call put_data(group, name, H5T_NATIVE_DOUBLE, shape(a, kind=hsize_t), c_loc(a))
  end subroutine put_real3

  subroutine put_int1(group, name, a)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    integer, intent(in), target, contiguous :: a(:)
    if (size(a) > 0) call put_data(group, name, H5T_NATIVE_INTEGER, shape(a, kind=hsize_t), c_loc(a))
  end subroutine put_int1

  !> Open a stored dataset and read its extents (rank must match); absent: dims = 0.
  subroutine open_set(group_id, name, dims, set_id, status)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    integer(hsize_t), intent(out) :: dims(:)
    integer(hid_t), intent(out) :: set_id
    integer, intent(out) :: status
    integer(hid_t) :: space_id
    integer(hsize_t) :: maxdims(size(dims))
    integer :: rank

    dims = 0
    set_id = -1
    status = 0
    if (.not. has_member(group_id, name)) return
    call h5dopen_f(group_id, name, set_id, status)
    if (status == 0) call h5dget_space_f(set_id, space_id, status)
    if (status == 0) call h5sget_simple_extent_ndims_f(space_id, rank, status)
    if (status == 0 .and. rank /= size(dims)) status = -1
    if (status == 0) call h5sget_simple_extent_dims_f(space_id, dims, maxdims, status)
    if (status == size(dims)) status = 0   ! it returns the rank on success
    call h5sclose_f(space_id, rank)
  end subroutine open_set

  !> The extents to allocate for reading dataset `name` into an array now of extents
  !> `current`: the stored ones, or for a dataset that was not stored (zero-sized) the leading
  !> extents of `current` and `n_absent` particles; after a failure, `current`.
  subroutine read_extents(group, name, current, n_absent, dims)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    integer(hsize_t), intent(in) :: current(:)
    integer, intent(in) :: n_absent
    integer(hsize_t), intent(out) :: dims(:)
    integer(hid_t) :: set_id
    integer :: closed

    dims = current
    if (group%status /= 0) return
    call open_set(group%id, name, dims, set_id, group%status)
    if (set_id >= 0) then
      call h5dclose_f(set_id, closed)
      if (group%status == 0) group%status = closed
    else if (group%status == 0) then
      dims = current
      dims(size(dims)) = int(n_absent, hsize_t)
    end if
    if (group%status /= 0) dims = current
  end subroutine read_extents

  !> Read dataset `name`, of HDF5 type `type_id`, into `buffer` (sized by read_extents); an
  !> absent dataset leaves the buffer as it is.
  subroutine read_data(group, name, type_id, buffer)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    integer(hid_t), intent(in) :: type_id
    type(c_ptr), value :: buffer   ! HDF5 takes the address as intent(inout)
    integer(hid_t) :: set_id
    integer :: closed

    if (group%status /= 0 .or. .not. has_member(group%id, name)) return
    call h5dopen_f(group%id, name, set_id, group%status)
    if (group%status /= 0) return
    call h5dread_f(set_id, type_id, buffer, group%status)
    call h5dclose_f(set_id, closed)
    if (group%status == 0) group%status = closed
  end subroutine read_data

  ! Read a stored array into `a`, reallocated to the extents read_extents gives and zero where
  ! nothing was stored.

  subroutine get_real1(group, name, a, n_absent)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    real(dp), allocatable, target, intent(inout) :: a(:)
    integer, intent(in) :: n_absent
    integer(hsize_t) :: dims(1)

    call read_extents(group, name, shape(a, kind=hsize_t), n_absent, dims)
    deallocate (a)
    allocate (a(dims(1)), source=0.0_dp)
    if (size(a) > 0) call read_data(group, name, H5T_NATIVE_DOUBLE, c_loc(a))
  end subroutine get_real1

  subroutine get_real2(group, name, a, n_absent)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    real(dp), allocatable, target, intent(inout) :: a(:, :)
    integer, intent(in) :: n_absent
    integer(hsize_t) :: dims(2)

    call read_extents(group, name, shape(a, kind=hsize_t), n_absent, dims)
    deallocate (a)
    allocate (a(dims(1), dims(2)), source=0.0_dp)
    if (size(a) > 0) call read_data(group, name, H5T_NATIVE_DOUBLE, c_loc(a))
  end subroutine get_real2

  subroutine get_real3(group, name, a, n_absent)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    real(dp), allocatable, target, intent(inout) :: a(:, :, :)
    integer, intent(in) :: n_absent
    integer(hsize_t) :: dims(3)

    call read_extents(group, name, shape(a, kind=hsize_t), n_absent, dims)
    deallocate (a)
    allocate (a(dims(1), dims(2), dims(3)), source=0.0_dp)
    if (size(a) > 0) call read_data(group, name, H5T_NATIVE_DOUBLE, c_loc(a))
  end subroutine get_real3

  subroutine get_int1(group, name, a, n_absent)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    integer, allocatable, target, intent(inout) :: a(:)
    integer, intent(in) :: n_absent
    integer(hsize_t) :: dims(1)

    call read_extents(group, name, shape(a, kind=hsize_t), n_absent, dims)
    deallocate (a)
    allocate (a(dims(1)), source=0)
    if (size(a) > 0) call read_data(group, name, H5T_NATIVE_INTEGER, c_loc(a))
  end subroutine get_int1

  subroutine put_real_scalar(group, name, value)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    real(dp), intent(in) :: value
    if (group%status == 0) call write_real_attribute(group%id, name, [value], group%status)
  end subroutine put_real_scalar

  subroutine put_int_scalar(group, name, value)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    integer, intent(in) :: value
    if (group%status == 0) call write_integer_attribute(group%id, name, value, group%status)
  end subroutine put_int_scalar

  !> Read attribute `name`, of HDF5 type `type_id`, into `buffer`.
  subroutine read_attribute(object_id, name, type_id, buffer, status)
    integer(hid_t), intent(in) :: object_id, type_id
    character(len=*), intent(in) :: name
    type(c_ptr), value :: buffer   ! HDF5 takes the address as intent(inout)
    integer, intent(out) :: status
    integer(hid_t) :: attr_id

    call h5aopen_f(object_id, name, attr_id, status)
    if (status == 0) call h5aread_f(attr_id, type_id, buffer, status)
    if (status == 0) call h5aclose_f(attr_id, status)
  end subroutine read_attribute

  subroutine get_real_scalar(group, name, value)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    real(dp), intent(out), target :: value
    value = 0.0_dp
    if (group%status == 0) call read_attribute(group%id, name, H5T_NATIVE_DOUBLE, c_loc(value), group%status)
  end subroutine get_real_scalar

  subroutine get_int_scalar(group, name, value)
    type(hdf5_group_t), intent(inout) :: group
    character(len=*), intent(in) :: name
    integer, intent(out), target :: value
    value = 0
    if (group%status == 0) call read_attribute(group%id, name, H5T_NATIVE_INTEGER, c_loc(value), group%status)
  end subroutine get_int_scalar

  ! ---- attributes; an existing attribute of the same name is replaced

  subroutine replace_attribute(object_id, name, status)
    integer(hid_t), intent(in) :: object_id
    character(len=*), intent(in) :: name
    integer, intent(out) :: status
    logical :: exists

    call h5aexists_f(object_id, name, exists, status)
    if (status == 0 .and. exists) call h5adelete_f(object_id, name, status)
  end subroutine replace_attribute

  subroutine write_string_attribute(object_id, name, text, status)
    integer(hid_t), intent(in) :: object_id
    character(len=*), intent(in) :: name, text
    integer, intent(out) :: status
    integer(hid_t) :: type_id, space_id, attr_id
    integer(hsize_t) :: dims(1)
    character(len=max(len(text), 1)) :: buffer

    buffer = text
    dims(1) = 1
    call replace_attribute(object_id, name, status)
    if (status /= 0) return
    call h5tcopy_f(H5T_FORTRAN_S1, type_id, status)
    if (status == 0) call h5tset_size_f(type_id, int(len(buffer), size_t), status)
    if (status == 0) call h5tset_strpad_f(type_id, H5T_STR_NULLPAD_F, status)
    if (status == 0) call h5screate_f(H5S_SCALAR_F, space_id, status)
    if (status == 0) call h5acreate_f(object_id, name, type_id, space_id, attr_id, status)
    if (status == 0) call h5awrite_f(attr_id, type_id, buffer, dims, status)
    if (status == 0) call h5aclose_f(attr_id, status)
    if (status == 0) call h5sclose_f(space_id, status)
    if (status == 0) call h5tclose_f(type_id, status)
  end subroutine write_string_attribute

  !> Attribute `name` of `count` values of HDF5 type `type_id` from `buffer`: a scalar when
  !> count is 1, else one-dimensional (with no values, `buffer` is not used).
  subroutine write_attribute(object_id, name, type_id, count, buffer, status)
    integer(hid_t), intent(in) :: object_id, type_id
    character(len=*), intent(in) :: name
    integer, intent(in) :: count
    type(c_ptr), intent(in) :: buffer
    integer, intent(out) :: status
    integer(hid_t) :: space_id, attr_id

    call replace_attribute(object_id, name, status)
    if (status /= 0) return
    if (count == 1) then
      call h5screate_f(H5S_SCALAR_F, space_id, status)
    else
      call h5screate_simple_f(1, [int(count, hsize_t)], space_id, status)
    end if
    if (status == 0) call h5acreate_f(object_id, name, type_id, space_id, attr_id, status)
    if (status == 0 .and. count > 0) call h5awrite_f(attr_id, type_id, buffer, status)
    if (status == 0) call h5aclose_f(attr_id, status)
    if (status == 0) call h5sclose_f(space_id, status)
  end subroutine write_attribute

  subroutine write_real_attribute(object_id, name, values, status)
    integer(hid_t), intent(in) :: object_id
    character(len=*), intent(in) :: name
    real(dp), intent(in), target, contiguous :: values(:)
    integer, intent(out) :: status
    type(c_ptr) :: buffer

    buffer = c_null_ptr
    if (size(values) > 0) buffer = c_loc(values)
    call write_attribute(object_id, name, H5T_NATIVE_DOUBLE, size(values), buffer, status)
  end subroutine write_real_attribute

  subroutine write_integer_attribute(object_id, name, value, status)
    integer(hid_t), intent(in) :: object_id
    character(len=*), intent(in) :: name
    integer, intent(in), target :: value
    integer, intent(out) :: status

    call write_attribute(object_id, name, H5T_NATIVE_INTEGER, 1, c_loc(value), status)
  end subroutine write_integer_attribute

end module hdf5_arrays
