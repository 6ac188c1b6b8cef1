!> Whole arrays and scalars in and out of an HDF5 group, for the results file and its restart
!> record: each array is one dataset of its own shape (the particle index last), each scalar an
!> attribute (an existing attribute of the same name is replaced). A status
!> other than 0 means the HDF5 call failed; callers turn it into an error with context.
module hdf5_arrays
  use hdf5
  use kinds, only: dp
  implicit none
  private
  public :: put_array, get_array, put_scalar, get_scalar, has_member, member_length
  public :: write_string_attribute, write_real_attribute, write_integer_attribute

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

  !> The number of elements of a one-dimensional dataset (-1 when absent or unreadable).
  integer function member_length(group_id, name) result(length)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    integer(hid_t) :: set_id
    integer(hsize_t) :: dims(1)
    integer :: status, closed

    length = -1
    call open_set(group_id, name, dims, set_id, status)
    if (status /= 0 .or. set_id < 0) return
    length = int(dims(1))
    call h5dclose_f(set_id, closed)
  end function member_length

  !> A dataset of the given extents and type; zero-sized arrays are not stored (get_array then
  !> leaves the array at zero particles).
  subroutine create_set(group_id, name, type_id, dims, set_id, status)
    integer(hid_t), intent(in) :: group_id, type_id
    character(len=*), intent(in) :: name
    integer(hsize_t), intent(in) :: dims(:)
    integer(hid_t), intent(out) :: set_id
    integer, intent(out) :: status
    integer(hid_t) :: space_id

    call h5screate_simple_f(size(dims), dims, space_id, status)
    if (status == 0) call h5dcreate_f(group_id, name, type_id, space_id, set_id, status)
    if (status == 0) call h5sclose_f(space_id, status)
  end subroutine create_set

  subroutine put_real1(group_id, name, a, status)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    real(dp), intent(in) :: a(:)
    integer, intent(out) :: status
    integer(hid_t) :: set_id
    integer(hsize_t) :: dims(1)

    status = 0
    if (size(a) == 0) return
    dims = shape(a, kind=hsize_t)
    call create_set(group_id, name, H5T_NATIVE_DOUBLE, dims, set_id, status)
    if (status == 0) call h5dwrite_f(set_id, H5T_NATIVE_DOUBLE, a, dims, status)
    if (status == 0) call h5dclose_f(set_id, status)
  end subroutine put_real1

  subroutine put_real2(group_id, name, a, status)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    real(dp), intent(in) :: a(:, :)
    integer, intent(out) :: status
    integer(hid_t) :: set_id
    integer(hsize_t) :: dims(2)

    status = 0
    if (size(a) == 0) return
    dims = shape(a, kind=hsize_t)
    call create_set(group_id, name, H5T_NATIVE_DOUBLE, dims, set_id, status)
    if (status == 0) call h5dwrite_f(set_id, H5T_NATIVE_DOUBLE, a, dims, status)
    if (status == 0) call h5dclose_f(set_id, status)
  end subroutine put_real2

  subroutine put_real3(group_id, name, a, status)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    real(dp), intent(in) :: a(:, :, :)
    integer, intent(out) :: status
    integer(hid_t) :: set_id
    integer(hsize_t) :: dims(3)

    status = 0
    if (size(a) == 0) return
    dims = shape(a, kind=hsize_t)
    call create_set(group_id, name, H5T_NATIVE_DOUBLE, dims, set_id, status)
    if (status == 0) call h5dwrite_f(set_id, H5T_NATIVE_DOUBLE, a, dims, status)
    if (status == 0) call h5dclose_f(set_id, status)
  end subroutine put_real3

  subroutine put_int1(group_id, name, a, status)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    integer, intent(in) :: a(:)
    integer, intent(out) :: status
    integer(hid_t) :: set_id
    integer(hsize_t) :: dims(1)

    status = 0
    if (size(a) == 0) return
    dims = shape(a, kind=hsize_t)
    call create_set(group_id, name, H5T_NATIVE_INTEGER, dims, set_id, status)
    if (status == 0) call h5dwrite_f(set_id, H5T_NATIVE_INTEGER, a, dims, status)
    if (status == 0) call h5dclose_f(set_id, status)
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

  !> Read a stored array into `a`, reallocated to the stored extents; a dataset that was not
  !> stored (zero-sized) leaves `a` with its leading extents and `n_absent` particles.
  subroutine get_real1(group_id, name, a, n_absent, status)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    real(dp), allocatable, intent(inout) :: a(:)
    integer, intent(in) :: n_absent
    integer, intent(out) :: status
    integer(hid_t) :: set_id
    integer(hsize_t) :: dims(1)

    call open_set(group_id, name, dims, set_id, status)
    if (status /= 0) return
    deallocate (a)
    if (set_id < 0) then
      allocate (a(n_absent))
      a = 0.0_dp
      return
    end if
    allocate (a(dims(1)))
    call h5dread_f(set_id, H5T_NATIVE_DOUBLE, a, dims, status)
    call close_set(set_id, status)
  end subroutine get_real1

  subroutine get_real2(group_id, name, a, n_absent, status)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    real(dp), allocatable, intent(inout) :: a(:, :)
    integer, intent(in) :: n_absent
    integer, intent(out) :: status
    integer(hid_t) :: set_id
    integer(hsize_t) :: dims(2)
    integer :: lead

    call open_set(group_id, name, dims, set_id, status)
    if (status /= 0) return
    lead = size(a, 1)
    deallocate (a)
    if (set_id < 0) then
      allocate (a(lead, n_absent))
      a = 0.0_dp
      return
    end if
    allocate (a(dims(1), dims(2)))
    call h5dread_f(set_id, H5T_NATIVE_DOUBLE, a, dims, status)
    call close_set(set_id, status)
  end subroutine get_real2

  subroutine get_real3(group_id, name, a, n_absent, status)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    real(dp), allocatable, intent(inout) :: a(:, :, :)
    integer, intent(in) :: n_absent
    integer, intent(out) :: status
    integer(hid_t) :: set_id
    integer(hsize_t) :: dims(3)
    integer :: lead(2)

    call open_set(group_id, name, dims, set_id, status)
    if (status /= 0) return
    lead = [size(a, 1), size(a, 2)]
    deallocate (a)
    if (set_id < 0) then
      allocate (a(lead(1), lead(2), n_absent))
      a = 0.0_dp
      return
    end if
    allocate (a(dims(1), dims(2), dims(3)))
    call h5dread_f(set_id, H5T_NATIVE_DOUBLE, a, dims, status)
    call close_set(set_id, status)
  end subroutine get_real3

  subroutine get_int1(group_id, name, a, n_absent, status)
    integer(hid_t), intent(in) :: group_id
    character(len=*), intent(in) :: name
    integer, allocatable, intent(inout) :: a(:)
    integer, intent(in) :: n_absent
    integer, intent(out) :: status
    integer(hid_t) :: set_id
    integer(hsize_t) :: dims(1)

    call open_set(group_id, name, dims, set_id, status)
    if (status /= 0) return
    deallocate (a)
    if (set_id < 0) then
      allocate (a(n_absent))
      a = 0
      return
    end if
    allocate (a(dims(1)))
    call h5dread_f(set_id, H5T_NATIVE_INTEGER, a, dims, status)
    call close_set(set_id, status)
  end subroutine get_int1

  !> Close a dataset after a read; the read's failure, if any, is the status reported.
  subroutine close_set(set_id, status)
    integer(hid_t), intent(in) :: set_id
    integer, intent(inout) :: status
    integer :: closed

    call h5dclose_f(set_id, closed)
    if (status == 0) status = closed
  end subroutine close_set

  subroutine put_real_scalar(object_id, name, value, status)
    integer(hid_t), intent(in) :: object_id
    character(len=*), intent(in) :: name
    real(dp), intent(in) :: value
    integer, intent(out) :: status
    call write_real_attribute(object_id, name, [value], status)
  end subroutine put_real_scalar

  subroutine put_int_scalar(object_id, name, value, status)
    integer(hid_t), intent(in) :: object_id
    character(len=*), intent(in) :: name
    integer, intent(in) :: value
    integer, intent(out) :: status
    call write_integer_attribute(object_id, name, value, status)
  end subroutine put_int_scalar

  subroutine get_real_scalar(object_id, name, value, status)
    integer(hid_t), intent(in) :: object_id
    character(len=*), intent(in) :: name
    real(dp), intent(out) :: value
    integer, intent(out) :: status
    integer(hid_t) :: attr_id
    integer(hsize_t), parameter :: dims(1) = 1

    value = 0.0_dp
    call h5aopen_f(object_id, name, attr_id, status)
    if (status == 0) call h5aread_f(attr_id, H5T_NATIVE_DOUBLE, value, dims, status)
    if (status == 0) call h5aclose_f(attr_id, status)
  end subroutine get_real_scalar

  subroutine get_int_scalar(object_id, name, value, status)
    integer(hid_t), intent(in) :: object_id
    character(len=*), intent(in) :: name
    integer, intent(out) :: value
    integer, intent(out) :: status
    integer(hid_t) :: attr_id
    integer(hsize_t), parameter :: dims(1) = 1

    value = 0
    call h5aopen_f(object_id, name, attr_id, status)
    if (status == 0) call h5aread_f(attr_id, H5T_NATIVE_INTEGER, value, dims, status)
    if (status == 0) call h5aclose_f(attr_id, status)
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

  subroutine write_real_attribute(object_id, name, values, status)
    integer(hid_t), intent(in) :: object_id
    character(len=*), intent(in) :: name
    real(dp), intent(in) :: values(:)
    integer, intent(out) :: status
    integer(hid_t) :: space_id, attr_id
    integer(hsize_t) :: dims(1)

    dims(1) = size(values)
    call replace_attribute(object_id, name, status)
    if (status /= 0) return
    if (size(values) == 1) then
      call h5screate_f(H5S_SCALAR_F, space_id, status)
    else
      call h5screate_simple_f(1, dims, space_id, status)
    end if
    if (status == 0) call h5acreate_f(object_id, name, H5T_NATIVE_DOUBLE, space_id, attr_id, status)
    if (status == 0) call h5awrite_f(attr_id, H5T_NATIVE_DOUBLE, values, dims, status)
    if (status == 0) call h5aclose_f(attr_id, status)
    if (status == 0) call h5sclose_f(space_id, status)
  end subroutine write_real_attribute

  subroutine write_integer_attribute(object_id, name, value, status)
    integer(hid_t), intent(in) :: object_id
    character(len=*), intent(in) :: name
    integer, intent(in) :: value
    integer, intent(out) :: status
    integer(hid_t) :: space_id, attr_id
    integer(hsize_t) :: dims(1)

    dims(1) = 1
    call replace_attribute(object_id, name, status)
    if (status /= 0) return
    call h5screate_f(H5S_SCALAR_F, space_id, status)
    if (status == 0) call h5acreate_f(object_id, name, H5T_NATIVE_INTEGER, space_id, attr_id, status)
    if (status == 0) call h5awrite_f(attr_id, H5T_NATIVE_INTEGER, value, dims, status)
    if (status == 0) call h5aclose_f(attr_id, status)
    if (status == 0) call h5sclose_f(space_id, status)
  end subroutine write_integer_attribute

end module hdf5_arrays
