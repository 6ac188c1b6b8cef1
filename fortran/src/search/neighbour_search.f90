!> Chooses the neighbour search the case asks for; every method returns the same pair list.
module neighbour_search
  use kinds, only: dp
  use pair_list, only: pair_list_t
  use case_type, only: search_direct
  use direct_search, only: find_pairs_direct
  implicit none
  private
  public :: find_pairs

contains

  subroutine find_pairs(method, x, h, kernel_id, pairs)
    integer, intent(in) :: method
    real(dp), intent(in) :: x(:, :), h(:)
    integer, intent(in) :: kernel_id
    type(pair_list_t), intent(inout) :: pairs

    select case (method)
    case (search_direct)
      call find_pairs_direct(x, h, kernel_id, pairs)
    case default
      call find_pairs_direct(x, h, kernel_id, pairs)
    end select
  end subroutine find_pairs

end module neighbour_search
