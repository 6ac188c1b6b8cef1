!> Sorting 64-bit keys with their permutation, for the position-code search.
!> - Straight insertion (the thesis's choice): close to O(N) on nearly sorted keys, which is
!>   what a re-sort after a few time steps sees; O(N^2) when many particles changed boxes.
!> - LSD radix sort, 11 bits a pass, only over the bits the keys use: O(N) whatever the order.
!> Both are stable, so equal keys keep their previous order and the result is deterministic.
module sorting
  use kinds, only: i8
  implicit none
  private
  public :: insertion_sort, radix_sort

contains

  !> Sort keys ascending, applying the same moves to order (order(k) = original index).
  !> With `budget`, give up once more than `budget` elements have been shifted (completed is
  !> then false and the keys are partly sorted): the caller falls back to radix_sort.
  subroutine insertion_sort(keys, order, budget, completed)
    integer(i8), intent(inout) :: keys(:)
    integer, intent(inout) :: order(:)
    integer(i8), intent(in), optional :: budget
    logical, intent(out), optional :: completed
    integer :: i, j, moving_index
    integer(i8) :: moving_key, shifted

    shifted = 0
    if (present(completed)) completed = .true.
    do i = 2, size(keys)
      if (present(budget)) then
        if (shifted > budget) then
          if (present(completed)) completed = .false.
          return
        end if
      end if
      moving_key = keys(i)
      if (keys(i - 1) <= moving_key) cycle
      moving_index = order(i)
      j = i - 1
      do while (j >= 1)
        if (keys(j) <= moving_key) exit
        keys(j + 1) = keys(j)
        order(j + 1) = order(j)
        j = j - 1
      end do
      keys(j + 1) = moving_key
      order(j + 1) = moving_index
      shifted = shifted + (i - 1 - j)
    end do
  end subroutine insertion_sort

  !> LSD radix sort, 11 bits a pass up to the highest bit set; a pass whose digit is the same
  !> for every key is skipped, and the passes go back and forth between two buffers.
  subroutine radix_sort(keys, order)
    integer(i8), intent(inout) :: keys(:)
    integer, intent(inout) :: order(:)
    integer, parameter :: bits = 11, buckets = 2**bits
    integer(i8), allocatable :: keys_tmp(:)
    integer, allocatable :: order_tmp(:), counts(:)
    integer(i8) :: largest
    integer :: shift, n
    logical :: in_tmp

    n = size(keys)
    if (n < 2) return
    largest = maxval(keys)
    allocate (keys_tmp(n), order_tmp(n), counts(0:buckets - 1))
    in_tmp = .false.
    shift = 0
    do while (shift < 63 .and. shiftr(largest, shift) > 0_i8)
      if (in_tmp) then
        call radix_pass(keys_tmp, order_tmp, keys, order, shift, counts, in_tmp)
      else
        call radix_pass(keys, order, keys_tmp, order_tmp, shift, counts, in_tmp)
      end if
      shift = shift + bits
    end do
    if (in_tmp) then
      keys = keys_tmp
      order = order_tmp
    end if
  end subroutine radix_sort

  !> One counting pass on the digit at `shift`, from (keys, order) into (keys_out, order_out);
  !> `moved` flips when the pass ran (a digit shared by all keys leaves them where they are).
  subroutine radix_pass(keys, order, keys_out, order_out, shift, counts, moved)
    integer(i8), intent(in) :: keys(:)
    integer, intent(in) :: order(:), shift
    integer(i8), intent(out) :: keys_out(:)
    integer, intent(out) :: order_out(:)
    integer, intent(inout) :: counts(0:)
    logical, intent(inout) :: moved
    integer :: k, bucket, total, c, n
    integer(i8) :: mask

    n = size(keys)
    mask = int(size(counts) - 1, i8)
    counts = 0
    do k = 1, n
      bucket = int(iand(shiftr(keys(k), shift), mask))
      counts(bucket) = counts(bucket) + 1
    end do
    if (maxval(counts) == n) return
    total = 0
    do bucket = 0, size(counts) - 1
      c = counts(bucket)
      counts(bucket) = total
      total = total + c
    end do
    do k = 1, n
      bucket = int(iand(shiftr(keys(k), shift), mask))
      counts(bucket) = counts(bucket) + 1
      keys_out(counts(bucket)) = keys(k)
      order_out(counts(bucket)) = order(k)
    end do
    moved = .not. moved
  end subroutine radix_pass

end module sorting
