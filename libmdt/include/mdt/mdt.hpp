// Umbrella header for the mdt library.
#pragma once
#include "mdt/error.hpp"
#include "mdt/codec.hpp"
#include "mdt/importance.hpp"
#include "mdt/io.hpp"
#include "mdt/synth.hpp"
#include "mdt/traversal.hpp"
#include "mdt/tree.hpp"
#include "mdt/version.hpp"
#include "mdt/volume.hpp"
