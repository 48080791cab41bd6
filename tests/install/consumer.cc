// Links the installed libraries and checks that the embedded default hand comes with them.
#include <iostream>

#include "toch/core/hand_model.h"
#include "toch/filter/one_euro.h"

int main() {
  const int vertices = toch::HandModel::Default().num_vertices();
  toch::filter::HandOneEuroFilter filter;
  filter.Filter(toch::HandParams{}, 0);
  std::cout << "default hand: " << vertices << " vertices\n";
  return vertices > 0 ? 0 : 1;
}
