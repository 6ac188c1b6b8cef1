!> The &sph group: kernel, density, search and the SPH options, each choice mapped to its
!> code through the parameter table.
module sph_group
  use errors, only: error_t, fatal_error, status_case_error
  use kernel, only: kernel_cubic_spline, kernel_quintic_spline, kernel_wendland_c2
  use neighbour_search, only: search_direct, search_cell_list, search_position_code
  use position_code, only: sort_auto, sort_insertion, sort_radix
  use group_reader, only: group_reader_t, entry_line, where
  use case_type, only: case_t, correction_none, correction_linear, correction_quadratic, &
    formulation_updated, formulation_total_lagrangian, density_summation, density_continuity
  implicit none
  private
  public :: read_sph

contains

  subroutine read_sph(context, case, error)
    type(group_reader_t), intent(inout) :: context
    type(case_t), intent(inout) :: case
    type(error_t), allocatable, intent(out) :: error

    call context%get_choice('kernel', [kernel_cubic_spline, kernel_quintic_spline, kernel_wendland_c2], &
      case%sph%kernel, error, text=case%sph%kernel_name)
    if (allocated(error)) return
    case%sph%search%kernel = case%sph%kernel
    call context%get_choice('density', [density_summation, density_continuity], case%sph%density, error)
    call context%get_choice('search', [search_direct, search_cell_list, search_position_code], &
      case%sph%search%method, error)
    call context%get('search_box', case%sph%search%box_factor, error)
    call context%get('search_skin', case%sph%search%skin_factor, error)
    call context%get_choice('search_sort', [sort_auto, sort_insertion, sort_radix], case%sph%search%sort, error)
    call context%get('search_check', case%sph%search_check, error)
    call context%get('h_factor', case%sph%h_factor, error)
    call context%get('alpha', case%sph%alpha, error)
    call context%get('beta', case%sph%beta, error)
    call context%get('eta', case%sph%eta, error)
    call context%get('xsph_epsilon', case%sph%xsph_epsilon, error)
    call context%get('viscosity_reconstruction', case%sph%viscosity_reconstruction, error)
    call context%get('artificial_stress', case%sph%artificial_stress, error)
    call context%get('artificial_stress_exponent', case%sph%artificial_stress_exponent, error)
    call context%get('density_filter_interval', case%sph%density_filter_interval, error)
    if (allocated(error)) return
    if (case%sph%density_filter_interval > 0 .and. case%sph%density /= density_continuity) then
      call fatal_error(error, status_case_error, where(context%path, entry_line(context, 'density_filter_interval')) &
        // '&sph: density_filter_interval re-initialises the continuity density; it has no meaning with ' // &
        "density = 'summation'")
      return
    end if
    call context%get_choice('gradient_correction', [correction_none, correction_linear, correction_quadratic], &
      case%sph%gradient_correction, error)
    call context%get_choice('formulation', [formulation_updated, formulation_total_lagrangian], &
      case%sph%formulation, error)
  end subroutine read_sph

end module sph_group
