!> The communication layer of a build without MPI (module comm's interface): one rank, every
!> collective returns what it is given (the counts, operations and roots have nothing to choose).
submodule (comm) comm_serial
  implicit none

contains

  module procedure comm_built_with_mpi
    comm_built_with_mpi = .false.
  end procedure comm_built_with_mpi

  module procedure comm_library
    text = 'none'
  end procedure comm_library

  module procedure comm_init
  end procedure comm_init

  module procedure comm_finalize
  end procedure comm_finalize

  module procedure comm_rank
    comm_rank = 0
  end procedure comm_rank

  module procedure comm_size
    comm_size = 1
  end procedure comm_size

  module procedure comm_active
    comm_active = .false.
  end procedure comm_active

  module procedure comm_time
    integer(i8) :: now, rate
    call system_clock(now, rate)
    comm_time = real(now, dp) / real(rate, dp)
  end procedure comm_time

  module procedure reduce_real
    out = value
  end procedure reduce_real

  module procedure reduce_int
    out = value
  end procedure reduce_int

  module procedure sum_int8
    out = value
  end procedure sum_int8

  module procedure comm_any
    out = value
  end procedure comm_any

  module procedure allgather_int
    out = reshape(values, [size(values), 1])
  end procedure allgather_int

  module procedure allgather_int8
    out = reshape(values, [size(values), 1])
  end procedure allgather_int8

  module procedure allgather_real
    out = reshape(values, [size(values), 1])
  end procedure allgather_real

  module procedure comm_alltoall
    received = send
  end procedure comm_alltoall

  module procedure alltoallv_real
    received = send(1:sum(receive_counts))
  end procedure alltoallv_real

  module procedure alltoallv_int8
    received = send(1:sum(receive_counts))
  end procedure alltoallv_int8

  module procedure comm_exchange
    received(1:sum(receive_counts)) = send(1:sum(receive_counts))
  end procedure comm_exchange

  module procedure comm_gatherv
    gathered = values
  end procedure comm_gatherv

  module procedure comm_bcast_text
  end procedure comm_bcast_text

end submodule comm_serial
