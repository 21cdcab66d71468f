"""Input checks shared by the public API.

Checks on shapes are static and run under ``jit``/``vmap`` too. Checks on values need
concrete arrays and are skipped for tracers, so functions stay transformable.
"""

from .arrays import as_real_array as as_real_array
from .arrays import check_finite as check_finite
from .arrays import check_shape as check_shape
from .arrays import concrete_matrix as concrete_matrix
from .arrays import describe as describe
from .arrays import format_values as format_values
from .arrays import is_concrete as is_concrete
from .arrays import shape_str as shape_str
from .arrays import worst_violation as worst_violation
from .keys import random_key as random_key
from .matrices import check_hurwitz as check_hurwitz
from .matrices import check_symmetric_positive_definite as check_symmetric_positive_definite
from .matrices import gain_matrix as gain_matrix
from .numbers import finite_number as finite_number
from .numbers import positive_int as positive_int
from .numbers import positive_number as positive_number
from .numbers import real_scalar as real_scalar
from .numbers import standard_deviation as standard_deviation
from .numbers import tolerance as tolerance
from .options import check_bool as check_bool
from .options import check_choice as check_choice
from .options import check_instance as check_instance
from .options import check_optional_bool as check_optional_bool
from .options import lookup as lookup
from .options import require as require
from .times import time_grid as time_grid
from .times import time_span as time_span
