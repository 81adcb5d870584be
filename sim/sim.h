// sim: the tabletop colored-object benchmark and its closed-loop simulator, and PushT.
//
// GenerateTabletop() writes a TFDS/RLDS dataset of scripted demonstrations whose episode
// metadata holds the planted ground truth (spurious grasps, unsafe hand-overs, the blue concept,
// paraphrased wording) and the full scene (TabletopMeta). Evaluate() resets the simulator to each recorded
// episode and runs a Policy in closed loop (FCL geometry: grasps, contacts, the restricted
// region), reporting task success, safety violations, contradiction probes and action audits.
//
// PushTEnv is gym-pusht's PushT on Chipmunk2D with its 96x96 renderer; CheckPushT() measures it
// against Diffusion Policy's recorded demonstrations; EvaluatePushT() runs a Policy in closed
// loop from seeded resets and recorded starts.
#pragma once

#include "sim/evaluate.h"
#include "sim/metrics.h"
#include "sim/policy.h"
#include "sim/pusht.h"
#include "sim/pusht_checks.h"
#include "sim/pusht_eval.h"
#include "sim/scene.h"
#include "sim/simulator.h"
#include "sim/tabletop.h"
#include "sim/tabletop_meta.h"
