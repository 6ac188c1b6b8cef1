!> What a material model is, as the rest of the solver needs to know it: the traits each model
!> module declares, from which the particle set's fields and the solver's passes follow (and
!> which Python reads through the API rather than keeping lists of its own).
module material_traits
  implicit none
  private
  public :: material_traits_t

  type :: material_traits_t
    character(len=16) :: name = ''            !< the case file's model name
    logical :: strength = .false.             !< carries a deviatoric stress (a solid)
    logical :: volumetric = .false.           !< pressure from the integrated volumetric strain
    logical :: granular = .false.             !< a granular material: loses contact, no tension
    logical :: loading_curve = .false.        !< needs a pressure-volume loading curve
    integer :: n_history = 0                  !< history variables a particle carries
    logical :: plastic = .false.              !< writes an equivalent plastic strain that grows
  end type material_traits_t

end module material_traits
