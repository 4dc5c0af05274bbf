"""Rules every FMU build applies the same way: the pythonfmu slave (``slave``) and the native C
layer (``native``, which compiles these numbers in through ``native.codegen``)."""

#: A step must start at the FMU's current time within this fraction of max(|t|, h)
#: (rounding of t_k + h by the master; far below any meaningful time shift).
TIME_RTOL = 1e-9
