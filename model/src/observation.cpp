#include "palletdock/model/observation.h"

namespace palletdock {

const char* ToString(ObservationStatus s) {
  switch (s) {
    case ObservationStatus::kOk: return "ok";
    case ObservationStatus::kNoPalletInView: return "no_pallet_in_view";
    case ObservationStatus::kTooFewPoints: return "too_few_points";
    case ObservationStatus::kAmbiguous: return "ambiguous";
    case ObservationStatus::kBadImage: return "bad_image";
    case ObservationStatus::kUnobservable: return "unobservable";
  }
  return "unknown";
}

}  // namespace palletdock
