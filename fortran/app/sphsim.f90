!> sphsim: run a case file and write HDF5 results.
!>   sphsim CASE.nml [-o OUT.h5] [--quiet]
!>   sphsim CASE.nml --restart OUT.h5 [--quiet]
!>   sphsim --describe [--markdown]
!>   sphsim --version
!>   mpirun -np N sphsim CASE.nml [-o OUT.h5]   (a build with MPI: -Dmpi=enabled)
!> Exit status: 0 done, 1 usage, 2 bad case input, 3 the run failed, 4 results could not be written.
program sphsim
  use, intrinsic :: iso_fortran_env, only: output_unit, error_unit
  use kinds, only: dp, i8
  use errors, only: error_t
  use parameters, only: describe_parameters
  use simulation, only: simulation_t, simulation_init, simulation_restart, simulation_advance, simulation_finish, &
    simulation_is_finished, simulation_particle_count
  use comm, only: comm_init, comm_finalize, comm_rank, comm_size, comm_built_with_mpi, comm_library
  use version, only: code_version
  implicit none

  character(len=:), allocatable :: case_path, out_path, restart_path, argument
  logical :: quiet, describe, markdown, root
  integer :: k, n_args
  type(simulation_t), allocatable :: sim
  type(error_t), allocatable :: error, finish_error

  quiet = .false.
  describe = .false.
  markdown = .false.
  case_path = ''
  out_path = ''
  restart_path = ''
  n_args = command_argument_count()
  k = 1
  do while (k <= n_args)
    argument = get_argument(k)
    select case (argument)
    case ('-h', '--help')
      call usage(output_unit)
      stop
    case ('--version')
      if (comm_built_with_mpi()) then
        write (output_unit, '(a)') 'sphsim (' // code_version // ')' // ' (MPI: ' // comm_library() // ')'
      else
        write (output_unit, '(a)') 'sphsim (' // code_version // ')' // ' (no MPI)'
      end if
      stop
    case ('-q', '--quiet')
      quiet = .true.
    case ('--describe')
      describe = .true.
    case ('--markdown')
      markdown = .true.
    case ('-o', '--output')
      if (k == n_args) call usage_error("option '" // argument // "' needs a file name")
      k = k + 1
      out_path = get_argument(k)
    case ('--restart')
      if (k == n_args) call usage_error("option '" // argument // "' needs the results file to continue")
      k = k + 1
      restart_path = get_argument(k)
    case default
      if (argument(1:1) == '-') call usage_error("unknown option '" // argument // "'")
      if (len(case_path) > 0) call usage_error("only one case file can be given")
      case_path = argument
    end select
    k = k + 1
  end do

  if (describe) then
    call describe_parameters(output_unit, markdown)
    stop
  end if
  if (.not. comm_built_with_mpi()) call refuse_several_ranks()
  call comm_init()
  root = comm_rank() == 0
  quiet = quiet .or. .not. root
  if (len(case_path) == 0) call usage_error('no case file given')
  if (len(restart_path) > 0) then
    if (len(out_path) > 0 .and. out_path /= restart_path) call usage_error('--restart continues writing ' // &
      'into the file it reads; leave out -o or give the same file')
    out_path = restart_path
  end if
  if (len(out_path) == 0) out_path = default_output(case_path)

  allocate (sim)
  if (len(restart_path) > 0) then
    call simulation_restart(sim, case_path, restart_path, error)
  else
    call simulation_init(sim, case_path, out_path, error)
  end if
  if (.not. allocated(error)) then
    if (.not. quiet .and. len(restart_path) > 0) then
      write (output_unit, '(a,i0,a,es11.4,a)') 'sphsim: ' // case_path // ' continues ' // out_path // &
        ' from step ', sim%step, ', t = ', sim%time, ', ' // trim(int_text(simulation_particle_count(sim))) // &
        ' particles'
    else if (.not. quiet) then
      write (output_unit, '(a)') 'sphsim: ' // case_path // ' -> ' // out_path // ', ' // &
        trim(int_text(simulation_particle_count(sim))) // ' particles' // trim(rank_text())
    end if
    call run_with_progress(sim, quiet, error)
  end if
  call simulation_finish(sim, finish_error)
  if (.not. allocated(error) .and. allocated(finish_error)) call move_alloc(finish_error, error)
  if (allocated(error)) then
    ! every rank holds the same error (simulation: agree); the first rank reports it
    if (root) then
      write (error_unit, '(a)') 'sphsim: error: ' // error%message
      if (sim%step > 0 .or. sim%output%frames > 0) write (error_unit, '(a)') 'sphsim: results so far are in ' // &
        out_path
    end if
    call exit_with(error%status)
  end if
  if (.not. quiet) write (output_unit, '(a,i0,a,es10.3,a)') 'sphsim: done, ', sim%step, ' steps to t = ', &
    sim%time, ', results in ' // out_path
  call comm_finalize()

contains

  function rank_text() result(text)
    character(len=:), allocatable :: text
    text = ''
    if (comm_size() > 1) text = ' on ' // trim(int_text(comm_size())) // ' MPI ranks'
  end function rank_text

  !> Step through the run, printing step, time, dt and ETA every progress_interval wall seconds.
  subroutine run_with_progress(sim, quiet, error)
    type(simulation_t), intent(inout) :: sim
    logical, intent(in) :: quiet
    type(error_t), allocatable, intent(out) :: error
    integer(i8) :: start, last, now, rate
    real(dp) :: elapsed, fraction, eta

    call system_clock(start, rate)
    last = start
    do while (.not. simulation_is_finished(sim))
      call simulation_advance(sim, 1, 0.0_dp, error)
      if (allocated(error)) return
      call system_clock(now)
      if (.not. quiet .and. real(now - last, dp) / real(rate, dp) >= sim%case%run%progress_interval) then
        last = now
        elapsed = real(now - start, dp) / real(rate, dp)
        fraction = 0.0_dp
        if (sim%case%run%t_end > 0.0_dp) fraction = sim%time / sim%case%run%t_end
        if (sim%case%run%n_steps > 0) fraction = max(fraction, real(sim%step, dp) / sim%case%run%n_steps)
        eta = 0.0_dp
        if (fraction > 0.0_dp) eta = elapsed * (1.0_dp - fraction) / fraction
        write (output_unit, '(a,i0,a,es11.4,a,es10.3,a,i0,a,f5.1,a,f0.1,a)') 'step ', sim%step, '  t = ', &
          sim%time, '  dt = ', sim%dt, '  particles ', simulation_particle_count(sim), '  ', 100.0_dp * fraction, &
          '%  ETA ', eta, ' s'
        flush (output_unit)
      end if
    end do
  end subroutine run_with_progress

  !> This build has no MPI: started by mpirun (or another MPI launcher) on several ranks, each
  !> copy would run the whole case into the same results file. The launchers say how many
  !> ranks there are in the environment (Open MPI: OMPI_COMM_WORLD_SIZE; MPICH and Intel MPI:
  !> PMI_SIZE), so refuse before anything is written.
  subroutine refuse_several_ranks()
    character(len=*), parameter :: names(2) = [character(len=20) :: 'OMPI_COMM_WORLD_SIZE', 'PMI_SIZE']
    character(len=32) :: text
    integer :: k, length, status, ranks

    do k = 1, size(names)
      call get_environment_variable(trim(names(k)), text, length, status)
      if (status /= 0 .or. length == 0) cycle
      read (text, *, iostat=status) ranks
      if (status /= 0 .or. ranks <= 1) cycle
      write (error_unit, '(a)') 'sphsim: error: started on ' // trim(int_text(ranks)) // ' MPI ranks (' // &
        trim(names(k)) // '), but this sphsim is a build without MPI: every rank would run the whole case ' // &
        'into the same file. Run it once, without mpirun (OpenMP threads: OMP_NUM_THREADS).'
      call exit_with(2)
    end do
  end subroutine refuse_several_ranks

  function get_argument(index) result(value)
    integer, intent(in) :: index
    character(len=:), allocatable :: value
    integer :: length

    call get_command_argument(index, length=length)
    allocate (character(len=length) :: value)
    if (length > 0) call get_command_argument(index, value)
  end function get_argument

  !> CASE.nml -> CASE.h5 in the current directory.
  function default_output(path) result(out)
    character(len=*), intent(in) :: path
    character(len=:), allocatable :: out
    integer :: slash, dot

    slash = index(path, '/', back=.true.)
    dot = index(path, '.', back=.true.)
    if (dot <= slash) dot = len(path) + 1
    out = path(slash + 1:dot - 1) // '.h5'
  end function default_output

  function int_text(value) result(text)
    integer, intent(in) :: value
    character(len=16) :: text
    write (text, '(i0)') value
  end function int_text

  subroutine usage(unit)
    integer, intent(in) :: unit
    write (unit, '(a)') 'usage: sphsim CASE.nml [-o OUT.h5] [--quiet]'
    write (unit, '(a)') '       sphsim CASE.nml --restart OUT.h5 [--quiet]'
    write (unit, '(a)') '       sphsim --describe [--markdown]'
    write (unit, '(a)') '       sphsim --version'
    write (unit, '(a)') '       mpirun -np N sphsim CASE.nml [-o OUT.h5]   (a build with MPI)'
    write (unit, '(a)') ''
    write (unit, '(a)') 'Runs an SPH case file and writes HDF5 results (H5Part layout).'
    write (unit, '(a)') '  -o, --output FILE  results file (default: CASE.h5 in the current directory)'
    write (unit, '(a)') '  --restart FILE     continue the run of CASE that wrote FILE from its last complete frame,'
    write (unit, '(a)') '                     writing on into FILE (the same steps as a run that never stopped)'
    write (unit, '(a)') '  -q, --quiet        no progress lines'
    write (unit, '(a)') '  --describe         print every case parameter: unit, default, allowed values'
    write (unit, '(a)') '  --markdown         with --describe: as the Markdown of cases/README.md'
    write (unit, '(a)') '  --version          the version, and the MPI library of a build with MPI'
    write (unit, '(a)') 'Exit status: 0 done, 1 usage, 2 bad case, 3 run failed, 4 results not written.'
  end subroutine usage

  subroutine usage_error(message)
    character(len=*), intent(in) :: message
    write (error_unit, '(a)') 'sphsim: ' // message
    call usage(error_unit)
    call exit_with(1)
  end subroutine usage_error

  subroutine exit_with(code)
    integer, intent(in) :: code
    call comm_finalize()
    select case (code)
    case (1)
      stop 1, quiet=.true.
    case (2)
      stop 2, quiet=.true.
    case (3)
      stop 3, quiet=.true.
    case default
      stop 4, quiet=.true.
    end select
  end subroutine exit_with

end program sphsim
