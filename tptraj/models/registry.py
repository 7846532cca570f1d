"""Importing this module registers every model (each module decorates its class with
`tptraj.models.protocol.register`)."""

import tptraj.models.ensemble
import tptraj.models.kmp
import tptraj.models.reference
import tptraj.models.tpgmm
import tptraj.models.tppromp
import tptraj.models.transformer  # noqa: F401
