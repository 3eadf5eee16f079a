// Caption templates and the token lexicon (see captions.h). Each family has several sentence
// shapes; subjects, verbs and adverbs come from synonym sets, and the parameters (speed, side,
// direction, repetitions) pick the words. The lexicon lists every word the templates can produce.
#include "data/synth/captions.h"

#include <algorithm>
#include <cctype>
#include <map>
#include <sstream>

namespace pm::data::synth {
namespace {

template <class T>
const T& pick(Rng& r, const std::vector<T>& v) {
  return v[static_cast<size_t>(r.integer(0, static_cast<int>(v.size()) - 1))];
}

std::string times_word(int n) {
  static const char* w[] = {"", "once", "twice", "three times", "four times", "five times", "six times",
                            "seven times", "eight times", "nine times", "ten times"};
  return n >= 1 && n <= 10 ? w[n] : "several times";
}

std::string subject(Rng& r) {
  return pick<std::string>(r, {"a person", "someone", "a man", "a woman", "the person", "a figure", "a human"});
}

// The third-person verb phrase of an arm overlay ("waving with the left hand").
std::string overlay_phrase(const MotionLabel& l, Rng& r) {
  const std::string side = l.overlay_side;
  if (l.overlay == "wave")
    return pick<std::string>(r, {"while waving with the " + side + " hand", "while waving the " + side + " hand",
                                 "and waves with the " + side + " hand"});
  if (l.overlay == "raise_arms")
    return side == "both" ? pick<std::string>(r, {"with both arms raised", "while raising both arms"})
                          : pick<std::string>(r, {"with the " + side + " arm raised", "while raising the " + side + " hand"});
  if (l.overlay == "clap") return pick<std::string>(r, {"while clapping", "and claps the hands"});
  return "";
}

std::string speed_adverb(double speed, double slow, double fast, Rng& r) {
  if (speed < slow) return pick<std::string>(r, {"slowly", "at a slow pace", "leisurely"});
  if (speed > fast) return pick<std::string>(r, {"quickly", "fast", "briskly"});
  return pick<std::string>(r, {"", "", "at a normal pace", "steadily"});
}

std::string join(std::initializer_list<std::string> parts) {
  std::string out;
  for (const std::string& p : parts) {
    if (p.empty()) continue;
    if (!out.empty()) out += ' ';
    out += p;
  }
  return out;
}

// Candidate captions of one family; several are drawn without repetition.
std::vector<std::string> candidates(const MotionLabel& l, Rng& r) {
  const std::string f = l.family;
  const int reps = static_cast<int>(l.number("repetitions", 1));
  const std::string times = times_word(reps);
  auto S = [&] { return subject(r); };
  std::vector<std::string> c;
  if (f == "walk" || f == "jog" || f == "run") {
    const double v = l.number("speed_mps");
    std::string adv = f == "walk" ? speed_adverb(v, 1.0, 1.35, r) : f == "run" ? speed_adverb(v, 3.3, 3.75, r) : "";
    const std::vector<std::string> verbs =
        f == "walk" ? std::vector<std::string>{"walks", "walks", "strolls", "moves"}
        : f == "jog" ? std::vector<std::string>{"jogs", "jogs", "runs slowly", "trots"}
                     : std::vector<std::string>{"runs", "runs", "sprints", "dashes"};
    const std::string curve = l.word("curve");
    const std::string path = curve == "straight"
                                 ? pick<std::string>(r, {"forward", "straight ahead", "ahead", "forward in a line"})
                                 : pick<std::string>(r, {"forward and curves to the " + curve,
                                                         "forward while turning " + curve,
                                                         "along a path that bends to the " + curve});
    const std::string end = l.word("ending") == "stop" ? pick<std::string>(r, {"and then stops", "and comes to a stop"}) : "";
    const std::string ov = overlay_phrase(l, r);
    c.push_back(join({S(), pick(r, verbs), path, adv, ov.empty() ? end : ov}));
    c.push_back(join({S(), pick(r, verbs), adv, path, ov}));
    c.push_back(join({S(), pick(r, verbs), path, end}));
    c.push_back(join({S(), "is", f == "walk" ? "walking" : f == "jog" ? "jogging" : "running", path, ov}));
    c.push_back(join({S(), f == "walk" ? "takes a walk" : f == "jog" ? "goes for a jog" : "runs", path, adv}));
    return c;
  }
  if (f == "walk_backwards") {
    const std::string adv = speed_adverb(l.number("speed_mps"), 0.7, 0.95, r);
    const std::string ov = overlay_phrase(l, r);
    c.push_back(join({S(), "walks backwards", adv, ov}));
    c.push_back(join({S(), "walks backward", ov}));
    c.push_back(join({S(), "steps backwards", adv}));
    c.push_back(join({S(), "moves backwards", pick<std::string>(r, {"step by step", "carefully", ""})}));
    c.push_back(join({S(), "is walking in reverse", ov}));
    return c;
  }
  if (f == "side_step") {
    const std::string d = l.word("direction");
    const std::string ov = overlay_phrase(l, r);
    c.push_back(join({S(), "side steps to the", d, ov}));
    c.push_back(join({S(), "steps sideways to the", d}));
    c.push_back(join({S(), "shuffles to the", d, ov}));
    c.push_back(join({S(), "moves sideways to the", d, pick<std::string>(r, {"slowly", ""})}));
    c.push_back(join({S(), "walks sideways towards the", d}));
    return c;
  }
  if (f == "turn_in_place") {
    const std::string d = l.word("direction");
    const double a = l.number("angle_deg");
    const std::string amount = a > 300 ? pick<std::string>(r, {"all the way around", "in a full circle"})
                               : a > 135 ? pick<std::string>(r, {"around", "to face the other way"})
                                         : pick<std::string>(r, {"ninety degrees", "a quarter turn"});
    c.push_back(join({S(), "turns", amount, "to the", d}));
    c.push_back(join({S(), "turns to the", d, "in place"}));
    c.push_back(join({S(), "rotates", d, "on the spot"}));
    c.push_back(join({S(), "stands and turns", d, amount}));
    c.push_back(join({S(), "spins", d, "in place"}));
    return c;
  }
  if (f == "walk_circle") {
    const std::string d = l.word("direction");
    const std::string dir = d == "left" ? "counterclockwise" : "clockwise";
    const std::string size = l.number("radius_m") < 1.5 ? "small" : "big";
    const std::string ov = overlay_phrase(l, r);
    c.push_back(join({S(), "walks in a", size, "circle", ov}));
    c.push_back(join({S(), "walks in a circle", dir}));
    c.push_back(join({S(), "walks around in a circle to the", d}));
    c.push_back(join({S(), "circles", dir, ov}));
    c.push_back(join({S(), "walks", dir, "in a", size, "circle"}));
    return c;
  }
  if (f == "march_in_place") {
    const std::string high = l.number("knee_lift_m") > 0.22 ? "high" : "";
    c.push_back(join({S(), "marches in place"}));
    c.push_back(join({S(), "marches on the spot lifting the knees", high}));
    c.push_back(join({S(), "steps in place raising the knees", high}));
    c.push_back(join({S(), "walks in place"}));
    c.push_back(join({S(), "is marching without moving forward"}));
    return c;
  }
  if (f == "jump_in_place" || f == "jump_forward") {
    const bool fw = f == "jump_forward";
    const std::string where = fw ? pick<std::string>(r, {"forward", "ahead"}) : pick<std::string>(r, {"in place", "on the spot", "up and down"});
    c.push_back(join({S(), "jumps", where, times}));
    c.push_back(join({S(), "hops", where, times}));
    c.push_back(join({S(), reps == 1 ? "does a jump" : "jumps repeatedly", where}));
    c.push_back(join({S(), "bends the knees and jumps", where}));
    c.push_back(join({S(), "leaps", fw ? "forward" : "up", times}));
    return c;
  }
  if (f == "squat") {
    const std::string arms = l.word("arms") == "forward" ? "with the arms stretched forward" : "";
    c.push_back(join({S(), "squats", times, arms}));
    c.push_back(join({S(), "does", reps == 1 ? "a squat" : "squats", arms}));
    c.push_back(join({S(), "crouches down and stands back up", times}));
    c.push_back(join({S(), "bends the knees and squats down", times}));
    c.push_back(join({S(), "performs", reps == 1 ? "one squat" : times_word(reps) == "twice" ? "two squats" : "several squats"}));
    return c;
  }
  if (f == "sit_down") {
    c.push_back(join({S(), "sits down"}));
    c.push_back(join({S(), "sits down on a chair"}));
    c.push_back(join({S(), "lowers the body and sits"}));
    c.push_back(join({S(), "takes a seat"}));
    c.push_back(join({S(), "goes from standing to sitting"}));
    return c;
  }
  if (f == "stand_up") {
    c.push_back(join({S(), "stands up"}));
    c.push_back(join({S(), "stands up from a chair"}));
    c.push_back(join({S(), "gets up from a seated position"}));
    c.push_back(join({S(), "rises from the chair"}));
    c.push_back(join({S(), "goes from sitting to standing"}));
    return c;
  }
  if (f == "bow") {
    const std::string deep = l.number("depth_deg") > 40 ? "deeply" : "slightly";
    c.push_back(join({S(), "bows", deep, reps > 1 ? times : ""}));
    c.push_back(join({S(), "bends forward at the waist", reps > 1 ? times : ""}));
    c.push_back(join({S(), "takes a bow"}));
    c.push_back(join({S(), "leans the upper body forward and back up", reps > 1 ? times : ""}));
    c.push_back(join({S(), "bows", deep}));
    return c;
  }
  if (f == "stretch") {
    const std::string first = l.word("first_side");
    c.push_back(join({S(), "stretches with both arms over the head"}));
    c.push_back(join({S(), "raises both arms and leans to the", first, "and then the other side"}));
    c.push_back(join({S(), "does a side stretch"}));
    c.push_back(join({S(), "stretches the arms up and bends sideways"}));
    c.push_back(join({S(), "reaches up and leans from side to side"}));
    return c;
  }
  if (f == "idle") {
    const bool look = l.word("look_around") == "yes";
    c.push_back(join({S(), "stands still"}));
    c.push_back(join({S(), "stands in place", look ? "looking around" : "shifting the weight"}));
    c.push_back(join({S(), "is standing idle"}));
    c.push_back(join({S(), "waits", look ? "and looks around" : "in place"}));
    c.push_back(join({S(), "stands there doing nothing"}));
    return c;
  }
  if (f == "wave") {
    const std::string h = l.word("hand");
    c.push_back(join({S(), "waves with the", h, "hand"}));
    c.push_back(join({S(), "raises the", h, "hand and waves"}));
    c.push_back(join({S(), "waves", h == "left" ? "the left hand" : "the right hand", pick<std::string>(r, {"hello", "goodbye", ""})}));
    c.push_back(join({S(), "lifts the", h, "arm and waves", times}));
    c.push_back(join({S(), "greets someone by waving the", h, "hand"}));
    return c;
  }
  if (f == "raise_arms") {
    const std::string d = l.word("direction");
    const std::string where = d == "up" ? "above the head" : d == "forward" ? "in front" : "out to the sides";
    c.push_back(join({S(), "raises both arms", where, reps > 1 ? times : ""}));
    c.push_back(join({S(), "lifts the arms", where}));
    c.push_back(join({S(), "puts both hands", d == "up" ? "up" : where, "and lowers them", reps > 1 ? times : ""}));
    c.push_back(join({S(), "holds the arms", where}));
    c.push_back(join({S(), "raises the arms", d == "up" ? "up" : d == "forward" ? "forward" : "sideways"}));
    return c;
  }
  if (f == "clap") {
    c.push_back(join({S(), "claps", reps > 2 ? "several times" : ""}));
    c.push_back(join({S(), "claps the hands"}));
    c.push_back(join({S(), "applauds"}));
    c.push_back(join({S(), "brings the hands together and claps"}));
    c.push_back(join({S(), "is clapping in front of the chest"}));
    return c;
  }
  if (f == "punch") {
    const std::string h = l.word("hand");
    const std::string with = h == "both" ? "with both hands" : "with the " + h + " hand";
    c.push_back(join({S(), "punches forward", with}));
    c.push_back(join({S(), "throws", reps == 1 ? "a punch" : "punches", with}));
    c.push_back(join({S(), h == "both" ? "punches left and right" : "punches " + times + " " + with}));
    c.push_back(join({S(), "boxes", h == "both" ? "alternating hands" : with}));
    c.push_back(join({S(), "jabs forward", with}));
    return c;
  }
  if (f == "kick") {
    const std::string leg = l.word("leg");
    const std::string high = l.number("height_m") > 0.45 ? "high" : "";
    c.push_back(join({S(), "kicks", high, "with the", leg, "leg"}));
    c.push_back(join({S(), "kicks forward with the", leg, "foot", reps > 1 ? times : ""}));
    c.push_back(join({S(), "does a", high, "kick with the", leg, "leg"}));
    c.push_back(join({S(), "lifts the", leg, "leg and kicks", times}));
    c.push_back(join({S(), "kicks", times, "using the", leg, "leg"}));
    return c;
  }
  if (f == "throw") {
    const std::string h = l.word("hand");
    c.push_back(join({S(), "throws something with the", h, "hand"}));
    c.push_back(join({S(), "throws a ball", h == "left" ? "left handed" : "right handed"}));
    c.push_back(join({S(), "winds up and throws with the", h, "arm", reps > 1 ? times : ""}));
    c.push_back(join({S(), "pitches a ball overhand with the", h, "hand"}));
    c.push_back(join({S(), "makes a throwing motion with the", h, "arm"}));
    return c;
  }
  return {join({S(), "moves"}), join({S(), "moves around"}), join({S(), "is moving"})};
}

std::vector<std::string> pair_candidates(const MotionLabel& l, Rng& r) {
  const std::string f = l.family;
  std::vector<std::string> c;
  auto P = [&] { return pick<std::string>(r, {"two people", "two persons", "a pair of people"}); };
  auto A = [&] { return pick<std::string>(r, {"a person", "one person", "someone"}); };
  if (f == "shake_hands") {
    c = {P() + " shake hands", A() + " shakes hands with another person", P() + " greet each other with a handshake",
         "two people walk up to each other and shake hands", P() + " shake their right hands",
         A() + " greets a friend with a handshake"};
  } else if (f == "high_five") {
    c = {P() + " give each other a high five", A() + " gives another person a high five",
         P() + " slap their hands together above their heads", "two friends do a high five",
         P() + " raise their hands and high five"};
  } else if (f == "hug") {
    c = {P() + " hug each other", A() + " hugs another person", P() + " embrace",
         "two people walk towards each other and hug", P() + " give each other a warm hug"};
  } else if (f == "kick_dodge") {
    c = {A() + " kicks at another person who dodges", A() + " kicks and the other person steps aside",
         A() + " dodges a kick from another person", P() + " fight and one of them kicks while the other avoids it",
         A() + " tries to kick someone who moves out of the way"};
  } else if (f == "push_stumble") {
    c = {A() + " pushes another person who stumbles backwards", A() + " shoves someone and they stagger back",
         A() + " is pushed and stumbles back", P() + " stand facing each other and one pushes the other",
         A() + " pushes the other person away with both hands"};
  } else if (f == "walk_side_by_side") {
    c = {P() + " walk side by side", P() + " walk next to each other", P() + " walk together in the same direction",
         "two friends walk forward side by side", A() + " walks beside another person"};
  } else if (f == "pass_each_other") {
    c = {P() + " walk past each other", P() + " walk towards each other and pass",
         "two people cross paths while walking", A() + " walks by another person coming the other way",
         P() + " pass each other walking in opposite directions"};
  } else if (f == "spar") {
    c = {P() + " spar with each other", P() + " are boxing", "two people throw punches at each other",
         P() + " practice fighting", A() + " spars with a partner exchanging punches"};
  } else {
    c = {P() + " interact", P() + " move together", P() + " stand together", P() + " face each other",
         P() + " are together"};
  }
  return c;
}

std::vector<std::string> choose(std::vector<std::string> c, Rng& r, int n) {
  // Partial Fisher-Yates: n distinct sentences (duplicates after synonym choice are dropped).
  std::vector<std::string> out;
  for (size_t i = 0; i < c.size() && static_cast<int>(out.size()) < n; ++i) {
    const size_t j = i + static_cast<size_t>(r.integer(0, static_cast<int>(c.size() - i) - 1));
    std::swap(c[i], c[j]);
    if (std::find(out.begin(), out.end(), c[i]) == out.end()) out.push_back(c[i]);
  }
  while (static_cast<int>(out.size()) < n) out.push_back(out.empty() ? "a person moves" : out.back());
  return out;
}

struct Entry {
  const char* lemma;
  const char* pos;
};

const std::map<std::string, Entry>& lexicon() {
  static const std::map<std::string, Entry> lex = [] {
    std::map<std::string, Entry> m;
    auto add = [&](std::initializer_list<const char*> words, const char* pos) {
      for (const char* w : words) m[w] = {w, pos};
    };
    add({"a", "the", "an", "another", "both", "each", "all", "every"}, "DET");
    add({"someone", "something", "they", "them", "one", "other", "their", "it"}, "PRON");
    add({"person", "man", "woman", "figure", "human", "pace", "line", "path", "circle", "spot", "knee", "knees",
         "jump", "squat", "squats", "chair", "body", "position", "waist", "bow", "stretch", "weight", "nothing",
         "hand", "hands", "arm", "arms", "head", "sides", "side", "front", "chest", "punch", "punches", "leg", "foot",
         "kick", "ball", "motion", "people", "persons", "pair", "friend", "friends", "handshake", "hug", "way",
         "direction", "directions", "partner", "times", "degrees", "quarter", "turn", "seat", "upper", "hello",
         "goodbye", "five", "paths", "place", "stop", "heads", "jog"},
        "NOUN");
  for (const auto& [form, lemma] :
         std::vector<std::pair<const char*, const char*>>{
             {"knees", "knee"}, {"squats", "squat"}, {"hands", "hand"}, {"arms", "arm"}, {"sides", "side"},
             {"punches", "punch"}, {"people", "people"}, {"persons", "person"}, {"friends", "friend"},
             {"directions", "direction"}, {"times", "time"}, {"heads", "head"}, {"degrees", "degree"}, {"paths", "path"}})
      m[form] = {lemma, "NOUN"};
    for (const auto& [form, lemma] : std::vector<std::pair<const char*, const char*>>{
             {"walks", "walk"}, {"walk", "walk"}, {"walking", "walk"}, {"strolls", "stroll"}, {"moves", "move"},
             {"move", "move"}, {"moving", "move"}, {"jogs", "jog"}, {"jogging", "jog"}, {"runs", "run"},
             {"running", "run"}, {"trots", "trot"}, {"sprints", "sprint"}, {"dashes", "dash"}, {"curves", "curve"},
             {"turning", "turn"}, {"bends", "bend"}, {"stops", "stop"}, {"comes", "come"}, {"is", "be"},
             {"are", "be"}, {"takes", "take"}, {"goes", "go"}, {"waving", "wave"}, {"waves", "wave"},
             {"raised", "raise"}, {"raising", "raise"}, {"raises", "raise"}, {"clapping", "clap"}, {"claps", "clap"},
             {"steps", "step"}, {"step", "step"}, {"shuffles", "shuffle"}, {"turns", "turn"}, {"rotates", "rotate"},
             {"stands", "stand"}, {"spins", "spin"}, {"circles", "circle"}, {"marches", "march"},
             {"marching", "march"}, {"lifting", "lift"}, {"lifts", "lift"}, {"jumps", "jump"}, {"hops", "hop"},
             {"does", "do"}, {"leaps", "leap"}, {"crouches", "crouch"}, {"performs", "perform"}, {"sits", "sit"},
             {"lowers", "lower"}, {"gets", "get"}, {"rises", "rise"}, {"standing", "stand"}, {"sitting", "sit"},
             {"seated", "seat"}, {"bows", "bow"}, {"leans", "lean"}, {"stretches", "stretch"}, {"reaches", "reach"},
             {"looking", "look"}, {"looks", "look"}, {"shifting", "shift"}, {"waits", "wait"}, {"doing", "do"},
             {"greets", "greet"}, {"greet", "greet"}, {"puts", "put"}, {"holds", "hold"}, {"applauds", "applaud"},
             {"brings", "bring"}, {"throws", "throw"}, {"throw", "throw"}, {"boxes", "box"}, {"boxing", "box"},
             {"jabs", "jab"}, {"kicks", "kick"}, {"using", "use"}, {"winds", "wind"}, {"pitches", "pitch"},
             {"makes", "make"}, {"throwing", "throw"}, {"shake", "shake"}, {"shakes", "shake"}, {"give", "give"},
             {"gives", "give"}, {"slap", "slap"}, {"do", "do"}, {"raise", "raise"}, {"hug", "hug"},
             {"hugs", "hug"}, {"embrace", "embrace"}, {"dodges", "dodge"}, {"fight", "fight"},
             {"avoids", "avoid"}, {"tries", "try"}, {"pushes", "push"}, {"shoves", "shove"},
             {"stagger", "stagger"}, {"pushed", "push"}, {"stumbles", "stumble"}, {"stand", "stand"},
             {"cross", "cross"}, {"coming", "come"}, {"pass", "pass"}, {"spar", "spar"}, {"practice", "practice"},
             {"fighting", "fight"}, {"spars", "spar"}, {"exchanging", "exchange"}, {"interact", "interact"},
             {"bending", "bend"}, {"alternating", "alternate"}, {"stretched", "stretch"}, {"facing", "face"}, {"face", "face"}, {"kick", "kick"}})
      m[form] = {lemma, "VERB"};
    add({"forward", "ahead", "straight", "slowly", "leisurely", "quickly", "fast", "briskly", "steadily",
         "backwards", "backward", "sideways", "carefully", "then", "around", "counterclockwise", "clockwise",
         "once", "twice", "repeatedly", "deeply", "slightly", "still", "there", "up", "down", "back", "away",
         "together", "aside", "overhand", "high", "in", "by"},
        "ADV");
    add({"to", "in", "at", "along", "towards", "on", "with", "from", "above", "of", "over", "without", "by",
         "beside", "next", "past", "into", "out", "like", "after", "for"},
        "ADP");
    m["in"] = {"in", "ADP"};
    m["by"] = {"by", "ADP"};
    add({"and", "or"}, "CCONJ");
    add({"while", "who"}, "SCONJ");
    add({"left", "right", "slow", "normal", "small", "big", "full", "high", "other", "same", "seated", "idle",
         "warm", "opposite", "several", "handed", "reverse"},
        "ADJ");
    m["left"] = {"left", "ADJ"};
    add({"two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "ninety"}, "NUM");
    add({"that", "which"}, "PRON");
    m["nothing"] = {"nothing", "PRON"};
    m["one"] = {"one", "NUM"};
    return m;
  }();
  return lex;
}

std::vector<std::string> words_of(const std::string& caption) {
  std::vector<std::string> w;
  std::string cur;
  for (char ch : caption) {
    const unsigned char u = static_cast<unsigned char>(ch);
    if (std::isalpha(u)) cur += static_cast<char>(std::tolower(u));
    else if (!cur.empty()) w.push_back(cur), cur.clear();
  }
  if (!cur.empty()) w.push_back(cur);
  return w;
}

}  // namespace

std::vector<std::string> make_captions(const MotionLabel& label, Rng& rng, int n) {
  return choose(candidates(label, rng), rng, n);
}

std::vector<std::string> make_pair_captions(const MotionLabel& label, Rng& rng, int n) {
  return choose(pair_candidates(label, rng), rng, n);
}

std::string token_line(const std::string& caption) {
  std::string out;
  for (const std::string& w : words_of(caption)) {
    const auto it = lexicon().find(w);
    const std::string lemma = it == lexicon().end() ? w : it->second.lemma;
    const std::string pos = it == lexicon().end() ? "NOUN" : it->second.pos;
    if (!out.empty()) out += ' ';
    out += lemma + "/" + pos;
  }
  return out;
}

std::vector<std::string> unknown_words(const std::string& caption) {
  std::vector<std::string> out;
  for (const std::string& w : words_of(caption))
    if (!lexicon().count(w)) out.push_back(w);
  return out;
}

std::string mirror_caption(const std::string& caption) {
  // Whole words only ("rightly" stays); both swaps in one pass.
  std::string out;
  size_t i = 0;
  while (i < caption.size()) {
    if (std::isalpha(static_cast<unsigned char>(caption[i]))) {
      size_t j = i;
      while (j < caption.size() && std::isalpha(static_cast<unsigned char>(caption[j]))) ++j;
      std::string w = caption.substr(i, j - i);
      if (w == "left") w = "right";
      else if (w == "right") w = "left";
      else if (w == "Left") w = "Right";
      else if (w == "Right") w = "Left";
      else if (w == "clockwise") w = "counterclockwise";
      else if (w == "counterclockwise") w = "clockwise";
      out += w;
      i = j;
    } else {
      out += caption[i++];
    }
  }
  return out;
}

}  // namespace pm::data::synth
