/* The build configuration the OSQP public headers include (OSQP generates it at build time).
 * The osqp wheel is built with double values and int indices (OSQP_USE_FLOAT and OSQP_USE_LONG
 * unset); planners/compiled.py checks that at run time before it uses the compiled CLF-CBF loop. */
#ifndef OSQP_CONFIGURE_H
#define OSQP_CONFIGURE_H
#endif
