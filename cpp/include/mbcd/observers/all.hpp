// All disturbance observers (paper section 2.2).
#pragma once

#include "mbcd/observers/direct.hpp"
#include "mbcd/observers/filtered_dynamics.hpp"
#include "mbcd/observers/kalman.hpp"
#include "mbcd/observers/momentum.hpp"
#include "mbcd/observers/ndob.hpp"
#include "mbcd/observers/observer.hpp"
#include "mbcd/observers/sliding_mode.hpp"
