!> Turns the case's lattice generators into particles. A generator fills [x_min, x_max] with a
!> lattice of the given spacing: n_d = nint((x_max - x_min)/spacing) points per direction at
!> x_min + (k - 1 + offset) spacing. Mass = density * spacing^dim, so regions of different
!> spacing and density can carry equal masses (the Liu & Liu shock tube).
module particle_setup
  use kinds, only: dp
  use errors, only: error_t, fatal_error, status_case_error
  use strings, only: to_text
  use case_type, only: case_t, generator_settings_t
  use particles, only: particles_t, allocate_particles, type_real
  implicit none
  private
  public :: create_particles

  integer, parameter :: max_particles = 200000000

contains

  subroutine create_particles(case, p, error)
    type(case_t), intent(in) :: case
    type(particles_t), intent(out) :: p
    type(error_t), allocatable, intent(out) :: error
    integer :: g, dim, total, next
    integer :: counts(3)
    real(dp) :: estimate

    dim = case%run%dimension
    total = 0
    do g = 1, size(case%generators)
      call lattice_counts(case%generators(g), dim, counts, estimate)
      if (estimate > real(max_particles, dp)) then
        call fatal_error(error, status_case_error, case%path // ": &particles group " // to_text(g) // &
          " would create " // to_text(estimate) // " particles; the limit is " // to_text(max_particles) // &
          " (check spacing against x_min/x_max)")
        return
      end if
      if (product(counts(1:dim)) == 0) then
        call fatal_error(error, status_case_error, case%path // ": &particles group " // to_text(g) // &
          " creates no particle: spacing " // to_text(case%generators(g)%spacing) // &
          " is larger than the region")
        return
      end if
      total = total + product(counts(1:dim))
    end do

    call allocate_particles(p, total, dim, 0, 0)
    next = 0
    do g = 1, size(case%generators)
      call fill_lattice(case%generators(g), case%sph%h_factor, dim, p, next)
    end do
  end subroutine create_particles

  subroutine lattice_counts(gen, dim, counts, estimate)
    type(generator_settings_t), intent(in) :: gen
    integer, intent(in) :: dim
    integer, intent(out) :: counts(3)
    real(dp), intent(out) :: estimate
    real(dp) :: extent
    integer :: d

    counts = 1
    estimate = 1.0_dp
    do d = 1, dim
      extent = (gen%x_max(d) - gen%x_min(d)) / gen%spacing
      estimate = estimate * extent
      if (extent > real(max_particles, dp)) then
        counts(d) = max_particles
      else
        counts(d) = nint(extent)
      end if
    end do
  end subroutine lattice_counts

  subroutine fill_lattice(gen, h_factor, dim, p, next)
    type(generator_settings_t), intent(in) :: gen
    real(dp), intent(in) :: h_factor
    integer, intent(in) :: dim
    type(particles_t), intent(inout) :: p
    integer, intent(inout) :: next
    integer :: counts(3), i, j, k, idx(3)
    real(dp) :: estimate, mass, h

    call lattice_counts(gen, dim, counts, estimate)
    mass = gen%density * gen%spacing**dim
    h = gen%h
    if (h <= 0.0_dp) h = h_factor * gen%spacing
    do k = 1, counts(3)
      do j = 1, counts(2)
        do i = 1, counts(1)
          next = next + 1
          idx = [i, j, k]
          p%x(1:dim, next) = gen%x_min(1:dim) + (real(idx(1:dim) - 1, dp) + gen%offset) * gen%spacing
          p%v(1:dim, next) = gen%velocity(1:dim)
          p%mass(next) = mass
          p%rho(next) = gen%density
          p%e(next) = gen%energy
          p%h(next) = h
          p%id(next) = next
          p%ptype(next) = type_real
          p%material(next) = gen%material_index
        end do
      end do
    end do
  end subroutine fill_lattice

end module particle_setup
