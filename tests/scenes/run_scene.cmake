# Runs one shipped scene to its own run.end and requires `stable: true`, an
# exact mass budget and liquid ledger, and no warning (soak run --json).
# -DCLI= -DSCENE= -DOUT=
execute_process(COMMAND ${CLI} run ${SCENE} --out ${OUT} --json
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "soak run ${SCENE} exited ${rc}:\n${err}\n${out}")
endif()
string(JSON stable GET "${out}" stable)
string(JSON steps GET "${out}" steps)
string(JSON retried GET "${out}" retried_steps)
string(JSON redos GET "${out}" step_redos)
string(JSON sim GET "${out}" sim_time)
string(JSON drift GET "${out}" mass relative_drift)
string(JSON capped GET "${out}" not_converged_steps)
string(JSON exact GET "${out}" mass ledger_exact)
message(STATUS "${SCENE}: stable ${stable}, ${steps} steps to t = ${sim} s, ${retried} steps redone (${redos} redos), "
               "${capped} capped density solves, mass drift ${drift}, ledger exact ${exact}")
if(NOT stable)
  message(FATAL_ERROR "not stable:\n${out}")
endif()
if(drift GREATER 1e-9 OR drift LESS -1e-9)
  message(FATAL_ERROR "the mass budget does not close: relative drift ${drift}")
endif()
if(NOT exact)
  message(FATAL_ERROR "the liquid ledger does not close:\n${out}")
endif()
# a shipped scene runs without a warning from the library (a light cloth coupled weakly, a fluid
# too full for a cloth's drops, a capped solve, ...): its numbers in the docs assume none
string(JSON nwarn LENGTH "${out}" warnings)
if(nwarn GREATER 0)
  string(JSON warnings GET "${out}" warnings)
  message(FATAL_ERROR "the library warned ${nwarn} time(s): ${warnings}")
endif()
