!> Integer handles for simulations created from Python, so several can live in one process.
!> The Python side only ever sees the handle; the simulation stays in Fortran.
module simulation_handles
  use simulation, only: simulation_t
  implicit none
  private
  public :: new_handle, get_simulation, free_handle, valid_handle

  type :: slot_t
    type(simulation_t), allocatable :: sim
  end type slot_t

  type(slot_t), allocatable, target, save :: slots(:)

contains

  recursive integer function new_handle() result(handle)
    type(slot_t), allocatable :: grown(:)
    integer :: k

    if (.not. allocated(slots)) allocate (slots(4))
    do k = 1, size(slots)
      if (.not. allocated(slots(k)%sim)) then
        handle = k
        allocate (slots(k)%sim)
        return
      end if
    end do
    allocate (grown(2 * size(slots)))
    do k = 1, size(slots)
      call move_alloc(slots(k)%sim, grown(k)%sim)
    end do
    call move_alloc(grown, slots)
    handle = new_handle()
  end function new_handle

  logical function valid_handle(handle)
    integer, intent(in) :: handle
    valid_handle = .false.
    if (.not. allocated(slots)) return
    if (handle < 1 .or. handle > size(slots)) return
    valid_handle = allocated(slots(handle)%sim)
  end function valid_handle

  function get_simulation(handle) result(sim)
    integer, intent(in) :: handle
    type(simulation_t), pointer :: sim
    sim => slots(handle)%sim
  end function get_simulation

  subroutine free_handle(handle)
    integer, intent(in) :: handle
    if (valid_handle(handle)) deallocate (slots(handle)%sim)
  end subroutine free_handle

end module simulation_handles
