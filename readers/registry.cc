#include "readers/registry.h"

#include "readers/autoflow.h"
#include "readers/booster.h"
#include "readers/crestereo.h"
#include "readers/cvo.h"
#include "readers/dynamic_replica.h"
#include "readers/eth3d.h"
#include "readers/fallingthings.h"
#include "readers/flyingchairs.h"
#include "readers/hypersim.h"
#include "readers/kitti.h"
#include "readers/kubric.h"
#include "readers/megadepth.h"
#include "readers/middlebury2014.h"
#include "readers/sceneflow.h"
#include "readers/sintel.h"
#include "readers/spring.h"
#include "readers/tartanair.h"
#include "readers/vkitti2.h"

#include <stdexcept>
#include <string>
#include <vector>

namespace panconvert {
namespace {

// Every reader, training sets first in the order of the paper's table, then
// the evaluation sets: one line each.
const std::vector<const Reader*>& Registry() {
  static const std::vector<const Reader*> readers = {
      &FlyingChairsReader(),   &FlyingThings3DReader(),
      &MonkaaReader(),         &AutoFlowReader(),
      &DynamicReplicaReader(), &TartanAirReader(),
      &KubricReader(),         &CvoReader(),
      &Vkitti2Reader(),        &HypersimReader(),
      &MegaDepthReader(),      &CreStereoReader(),
      &FallingThingsReader(),  &SintelReader(),
      &Kitti2012Reader(),      &Kitti2015Reader(),
      &Middlebury2014Reader(), &Eth3dReader(),
      &SpringReader(),         &BoosterReader(),
  };
  return readers;
}

}  // namespace

std::span<const Reader* const> Readers() { return Registry(); }

const Reader* FindReader(std::string_view name) {
  for (const Reader* reader : Registry()) {
    if (reader->name() == name) return reader;
  }
  return nullptr;
}

const Reader& GetReader(std::string_view name) {
  if (const Reader* reader = FindReader(name)) return *reader;
  std::string known;
  for (const Reader* reader : Registry()) {
    known += known.empty() ? "" : ", ";
    known += reader->name();
  }
  throw std::invalid_argument("unknown dataset '" + std::string(name) +
                              "'; known: " + known);
}

}  // namespace panconvert
